#pragma once
// Internal: the fast path of the Python CSV readers (gbec.io.ndi, gbec.io.pose_csv), through the
// extension's _scan_csv; not installed.
//
// scan_csv reads the rows of a plain CSV block (the rows after a header) in one pass, converting
// the columns it is told to into numbers. It accepts only what it can read exactly as the careful
// Python path reads it (csv.reader, str.strip, float(), int()): anything else — a quote, a byte
// outside printable ASCII, a row of another width, a field longer than the limit — makes it give
// up (`simple == false`), and the caller reads the file the careful way, which names the file and
// line of the problem. A field that is not a plain number is not an error here either: its status
// says so and the caller decides (a pose field of a frame that is not tracked may hold anything).

#include <cstddef>
#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace gbec::detail {

/// What a column is read as: `Skip` ('-'), `Float` ('f'), `Int` ('i') or `Text` ('s').
enum class CsvKind : char { Skip = '-', Float = 'f', Int = 'i', Text = 's' };

/// Status of one numeric field.
enum CsvStatus : std::uint8_t {
  kCsvNumber = 0,  ///< a plain number, converted
  kCsvEmpty = 1,   ///< empty (after stripping spaces); the value is NaN (Float) or 0 (Int)
  kCsvOther = 2,   ///< anything else (nan, inf, 1_000, +5 as an Int, out of range, text); NaN or 0
};

/// The rows of a block, column by column (row-major N x columns of each kind, in column order).
struct CsvBlock {
  bool simple = false;               ///< false: the block holds something scan_csv does not read
  std::string reason;                ///< why not (for tests and debugging), empty when simple
  std::vector<std::int64_t> lines;   ///< (N,) the 1-based line of each row
  std::vector<double> floats;        ///< (N, number of Float columns)
  std::vector<std::uint8_t> float_status;
  std::vector<std::int64_t> ints;    ///< (N, number of Int columns)
  std::vector<std::uint8_t> int_status;
  /// Per Text column: its distinct values in order of first appearance, and (N,) codes into them.
  std::vector<std::vector<std::string>> text_values;
  std::vector<std::vector<std::int32_t>> text_codes;
};

/// Options of scan_csv, the same as those of the careful Python path's csv_rows.
struct CsvScanOptions {
  std::int64_t first_line = 1;      ///< the line number of the first byte of `data`
  bool skip_comments = false;       ///< skip rows whose first field starts with '#' (after spaces)
  bool drop_trailing_empty = false; ///< drop one trailing blank field (a line ending in a comma)
  std::size_t max_field_chars = 256;  ///< a longer field (before stripping) gives up
};

/// The rows of `data` (lines ending in \n, \r\n or \r; blank rows skipped), each of exactly
/// `kinds.size()` fields, `kinds[k]` a CsvKind character saying what column k is read as.
/// Never throws for any content of `data`; std::invalid_argument for a kinds character that is
/// not one of "-fis".
CsvBlock scan_csv(std::string_view data, std::string_view kinds, const CsvScanOptions& options = {});

}  // namespace gbec::detail
