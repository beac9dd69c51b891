// The fast path of the Python CSV readers; see csv_scan.hpp.
#include "csv_scan.hpp"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <limits>
#include <stdexcept>
#include <system_error>
#include <unordered_map>

namespace gbec::detail {
namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

bool is_digit(char c) { return c >= '0' && c <= '9'; }

/// `s` without leading and trailing spaces (the only whitespace scan_csv lets through, so the
/// same as Python's str.strip on it).
std::string_view strip(std::string_view s) {
  std::size_t b = 0;
  std::size_t e = s.size();
  while (b < e && s[b] == ' ') ++b;
  while (e > b && s[e - 1] == ' ') --e;
  return s.substr(b, e - b);
}

bool is_comment(std::string_view field) {
  std::size_t i = 0;
  while (i < field.size() && field[i] == ' ') ++i;
  return i < field.size() && field[i] == '#';
}

/// Powers of ten that are exact doubles.
constexpr double kExactPowersOfTen[] = {1e0,  1e1,  1e2,  1e3,  1e4,  1e5,  1e6,  1e7,  1e8,  1e9,  1e10, 1e11,
                                        1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22};

/// A plain decimal number, [+-]? (d+ [. d*] | . d+) ([eE] [+-]? d+)?: a subset of what Python's
/// float() reads (no underscores, inf, nan), which both read correctly rounded, so to the same
/// double. Out of range (what float() reads as inf or 0) is kCsvOther.
///
/// Most numbers in tracker files have at most 15 significant digits and a small exponent: their
/// digits m and power of ten are exact doubles, so m * 10^e (or m / 10^-e) is one correctly rounded
/// operation (Clinger 1990, the fast path of every correct strtod). Others go to std::from_chars.
std::uint8_t parse_float(std::string_view s, double& out) {
  out = kNaN;
  if (s.empty()) return kCsvEmpty;
  const std::size_t n = s.size();
  const bool negative = s[0] == '-';
  std::size_t i = (s[0] == '+' || s[0] == '-') ? 1 : 0;
  std::uint64_t mantissa = 0;  // the significant digits, while there are at most 19
  int significant = 0;
  bool exact = true;           // every significant digit is in `mantissa`
  int exponent10 = 0;          // the value is mantissa * 10^exponent10 (when exact)
  std::size_t digits = 0;
  const auto take = [&](char c) {
    const int d = c - '0';
    ++digits;
    if (mantissa == 0 && d == 0) return;  // a leading zero
    if (significant < 19) {
      mantissa = mantissa * 10 + static_cast<std::uint64_t>(d);
      ++significant;
    } else {
      exact = false;
    }
  };
  while (i < n && is_digit(s[i])) take(s[i++]);
  if (i < n && s[i] == '.') {
    ++i;
    while (i < n && is_digit(s[i])) take(s[i++]), --exponent10;
  }
  if (digits == 0) return kCsvOther;
  if (i < n && (s[i] == 'e' || s[i] == 'E')) {
    ++i;
    const bool negative_exponent = i < n && s[i] == '-';
    if (i < n && (s[i] == '+' || s[i] == '-')) ++i;
    std::size_t exponent_digits = 0;
    int e = 0;
    while (i < n && is_digit(s[i])) {
      if (e < 100000) e = e * 10 + (s[i] - '0');
      ++i, ++exponent_digits;
    }
    if (exponent_digits == 0) return kCsvOther;
    exponent10 += negative_exponent ? -e : e;
  }
  if (i != n) return kCsvOther;
  if (exact && mantissa <= (std::uint64_t{1} << 53) && exponent10 >= -22 && exponent10 <= 22) {
    const double m = static_cast<double>(mantissa);
    const double v = exponent10 < 0 ? m / kExactPowersOfTen[-exponent10] : m * kExactPowersOfTen[exponent10];
    out = negative ? -v : v;
    return kCsvNumber;
  }
  const char* first = s.data() + (s[0] == '+' ? 1 : 0);  // from_chars takes no '+'
  const char* last = s.data() + n;
  double v = 0.0;
  const auto [ptr, ec] = std::from_chars(first, last, v, std::chars_format::general);
  if (ec != std::errc() || ptr != last || !std::isfinite(v)) return kCsvOther;
  out = v;
  return kCsvNumber;
}

/// -?d{1,18}: what Python's int() reads, without '+', underscores or more digits than always fit
/// an int64.
std::uint8_t parse_int(std::string_view s, std::int64_t& out) {
  out = 0;
  if (s.empty()) return kCsvEmpty;
  const std::size_t sign = s[0] == '-' ? 1 : 0;
  const std::size_t digits = s.size() - sign;
  if (digits == 0 || digits > 18) return kCsvOther;
  for (std::size_t i = sign; i < s.size(); ++i)
    if (!is_digit(s[i])) return kCsvOther;
  const auto [ptr, ec] = std::from_chars(s.data(), s.data() + s.size(), out);
  if (ec != std::errc() || ptr != s.data() + s.size()) {
    out = 0;
    return kCsvOther;
  }
  return kCsvNumber;
}

/// What a byte is to the scan: part of a field, a comma, a line end, or one the fast path gives
/// up on (a quote, a control character, DEL, a byte beyond ASCII).
enum ByteClass : std::uint8_t { kField = 0, kComma = 1, kLineEnd = 2, kQuote = 3, kControl = 4, kNonAscii = 5 };

struct ByteClasses {
  std::uint8_t of[256];
  constexpr ByteClasses() : of() {
    for (int c = 0; c < 256; ++c)
      of[c] = c >= 0x80 ? kNonAscii : (c < 0x20 || c == 0x7f) ? kControl : kField;
    of[static_cast<int>(',')] = kComma;
    of[static_cast<int>('"')] = kQuote;
    of[static_cast<int>('\n')] = kLineEnd;
    of[static_cast<int>('\r')] = kLineEnd;
  }
};
constexpr ByteClasses kBytes;

CsvBlock gave_up(const std::string& why, std::int64_t line) {
  CsvBlock b;
  b.reason = why + " on line " + std::to_string(line);
  return b;
}

}  // namespace

CsvBlock scan_csv(std::string_view data, std::string_view kinds, const CsvScanOptions& options) {
  const std::size_t ncol = kinds.size();
  std::vector<std::size_t> slot(ncol, 0);  // column -> index among the columns of its kind
  std::size_t nfloat = 0, nint = 0, ntext = 0;
  for (std::size_t k = 0; k < ncol; ++k) {
    switch (static_cast<CsvKind>(kinds[k])) {
      case CsvKind::Float: slot[k] = nfloat++; break;
      case CsvKind::Int: slot[k] = nint++; break;
      case CsvKind::Text: slot[k] = ntext++; break;
      case CsvKind::Skip: break;
      default:
        throw std::invalid_argument(std::string("scan_csv: column kind '") + kinds[k] +
                                    "' is not one of '-' (skip), 'f' (float), 'i' (int), 's' (text)");
    }
  }
  if (ncol == 0) throw std::invalid_argument("scan_csv: no columns");

  CsvBlock b;
  const std::size_t rows_guess = static_cast<std::size_t>(std::count(data.begin(), data.end(), '\n')) + 1;
  b.lines.reserve(rows_guess);
  b.floats.reserve(rows_guess * nfloat);
  b.float_status.reserve(rows_guess * nfloat);
  b.ints.reserve(rows_guess * nint);
  b.int_status.reserve(rows_guess * nint);
  b.text_values.resize(ntext);
  b.text_codes.resize(ntext);
  for (auto& codes : b.text_codes) codes.reserve(rows_guess);
  std::vector<std::unordered_map<std::string_view, std::int32_t>> seen(ntext);

  const char* p = data.data();
  const std::size_t n = data.size();
  std::vector<std::string_view> fields;
  fields.reserve(ncol + 2);
  std::size_t pos = 0;
  std::int64_t line = options.first_line;
  while (pos < n) {
    const std::size_t start = pos;
    fields.clear();
    bool too_many = false;
    std::size_t field_start = pos;
    std::size_t i = pos;
    for (; i < n; ++i) {
      const std::uint8_t c = kBytes.of[static_cast<unsigned char>(p[i])];
      if (c == kField) continue;
      if (c == kComma) {
        // one more than the columns may be a trailing empty field; more are never read
        if (fields.size() <= ncol) fields.emplace_back(p + field_start, i - field_start);
        else too_many = true;
        field_start = i + 1;
        continue;
      }
      if (c == kLineEnd) break;
      return gave_up(c == kQuote ? "a quote" : c == kNonAscii ? "a byte beyond ASCII" : "a control character", line);
    }
    const std::size_t end = i;
    if (fields.size() <= ncol) fields.emplace_back(p + field_start, end - field_start);
    else too_many = true;
    pos = i >= n ? n : (p[i] == '\r' && i + 1 < n && p[i + 1] == '\n') ? i + 2 : i + 1;
    const std::int64_t this_line = line++;

    // the careful path's rules, in its order: blank rows, comments, a trailing empty field
    if (end == start) continue;
    if (fields.size() == 1 && strip(fields[0]).empty()) continue;
    if (options.skip_comments && is_comment(fields[0])) continue;
    if (too_many) return gave_up("more fields than columns", this_line);
    if (options.drop_trailing_empty && fields.size() > 1 && strip(fields.back()).empty()) fields.pop_back();
    if (fields.size() != ncol) return gave_up("a row of another width", this_line);
    for (const auto& f : fields)
      if (f.size() > options.max_field_chars) return gave_up("a field beyond the length limit", this_line);

    b.lines.push_back(this_line);
    for (std::size_t k = 0; k < ncol; ++k) {
      switch (static_cast<CsvKind>(kinds[k])) {
        case CsvKind::Float: {
          double v = kNaN;
          b.float_status.push_back(parse_float(strip(fields[k]), v));
          b.floats.push_back(v);
          break;
        }
        case CsvKind::Int: {
          std::int64_t v = 0;
          b.int_status.push_back(parse_int(strip(fields[k]), v));
          b.ints.push_back(v);
          break;
        }
        case CsvKind::Text: {
          const std::string_view v = strip(fields[k]);
          auto& values = b.text_values[slot[k]];
          if (values.size() >= static_cast<std::size_t>(std::numeric_limits<std::int32_t>::max()))
            return gave_up("too many distinct texts", this_line);
          const auto [it, added] = seen[slot[k]].try_emplace(v, static_cast<std::int32_t>(values.size()));
          if (added) values.emplace_back(v);
          b.text_codes[slot[k]].push_back(it->second);
          break;
        }
        case CsvKind::Skip: break;
      }
    }
  }
  b.simple = true;
  return b;
}

}  // namespace gbec::detail
