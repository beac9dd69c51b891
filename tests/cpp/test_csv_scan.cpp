// The fast path of the CSV readers (cpp/src/csv_scan.hpp). tests/python/test_io_fast.py checks it
// against the careful Python path; here: its rules, and the numbers against strtod (correctly
// rounded in glibc), under the sanitizers too.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <random>
#include <stdexcept>
#include <string>

#include "csv_scan.hpp"

using gbec::detail::CsvScanOptions;
using gbec::detail::scan_csv;

TEST(CsvScan, ReadsRowsWithTheirLinesAndSkipsBlankAndCommentRows) {
  CsvScanOptions options;
  options.first_line = 7;
  options.skip_comments = true;
  const auto b = scan_csv("1, a ,2.5\n\n  \n # a, comment\r\n-3,b,x\r4,a,\n", "isf", options);
  ASSERT_TRUE(b.simple) << b.reason;
  EXPECT_EQ(b.lines, (std::vector<std::int64_t>{7, 11, 12}));
  EXPECT_EQ(b.ints, (std::vector<std::int64_t>{1, -3, 4}));
  EXPECT_EQ(b.int_status, (std::vector<std::uint8_t>{0, 0, 0}));
  EXPECT_EQ(b.float_status, (std::vector<std::uint8_t>{0, 2, 1}));  // a number, text, empty
  EXPECT_EQ(b.floats[0], 2.5);
  EXPECT_TRUE(std::isnan(b.floats[1]) && std::isnan(b.floats[2]));
  ASSERT_EQ(b.text_values.size(), 1u);
  EXPECT_EQ(b.text_values[0], (std::vector<std::string>{"a", "b"}));
  EXPECT_EQ(b.text_codes[0], (std::vector<std::int32_t>{0, 1, 0}));
}

TEST(CsvScan, DropsOneTrailingEmptyFieldWhenAsked) {
  CsvScanOptions options;
  EXPECT_FALSE(scan_csv("1,2, \n", "ff", options).simple);
  options.drop_trailing_empty = true;
  const auto b = scan_csv("1,2, \n3,4\n", "ff", options);
  ASSERT_TRUE(b.simple) << b.reason;
  EXPECT_EQ(b.floats, (std::vector<double>{1, 2, 3, 4}));
}

TEST(CsvScan, GivesUpOnWhatOnlyTheCarefulPathReads) {
  for (const char* text : {"1,\"2\"\n", "1,2\x1b\n", "1,\xc3\xa9\n", "1,2\t\n", "1\n", "1,2,3,4\n"}) {
    const auto b = scan_csv(text, "ff");
    EXPECT_FALSE(b.simple) << text;
    EXPECT_NE(b.reason.find("line 1"), std::string::npos) << b.reason;
  }
  EXPECT_FALSE(scan_csv(std::string_view("1,2\0\n", 5), "ff").simple);  // a NUL byte
  CsvScanOptions options;
  options.max_field_chars = 4;
  EXPECT_FALSE(scan_csv("1,12345\n", "ff", options).simple);
  // a long comment is no field
  options.skip_comments = true;
  EXPECT_TRUE(scan_csv("# a long comment\n1,1234\n", "ff", options).simple);
}

TEST(CsvScan, NumbersAreWhatStrtodReadsOrLeftToTheCarefulPath) {
  std::mt19937_64 rng(12);
  std::uniform_int_distribution<int> digits(1, 17);
  std::uniform_int_distribution<int> exponent(-30, 30);
  std::uniform_real_distribution<double> unit(-1.0, 1.0);
  std::string data;
  std::vector<double> want;
  char buffer[64];
  for (int i = 0; i < 20000; ++i) {
    if (i % 2) {
      std::snprintf(buffer, sizeof buffer, "%.*f", digits(rng), unit(rng) * 1000.0);
    } else {
      std::snprintf(buffer, sizeof buffer, "%.*e", digits(rng), unit(rng) * std::pow(10.0, exponent(rng)));
    }
    data += buffer;
    data += '\n';
    want.push_back(std::strtod(buffer, nullptr));
  }
  for (const char* s : {"0.1", "+1.5", "-0", "1.", ".5", "5.e3", "1e23", "9007199254740993", "0.30000000000000004",
                        "2.2250738585072014e-308", "1.7976931348623157e308", "123456789012345678901234567890"}) {
    data += s;
    data += '\n';
    want.push_back(std::strtod(s, nullptr));
  }
  const auto b = scan_csv(data, "f");
  ASSERT_TRUE(b.simple) << b.reason;
  ASSERT_EQ(b.floats.size(), want.size());
  for (std::size_t i = 0; i < want.size(); ++i) {
    ASSERT_EQ(b.float_status[i], 0) << "line " << i + 1;
    ASSERT_EQ(std::memcmp(&b.floats[i], &want[i], sizeof(double)), 0) << "line " << i + 1 << ": " << b.floats[i];
  }
  EXPECT_TRUE(std::signbit(b.floats[want.size() - 10]));  // -0
  // beyond the range of doubles, and what float() reads but the fast path does not: kCsvOther
  const auto odd = scan_csv("1e400\ninf\nnan\n1_0\n0x10\n1e\n-\n", "f");
  ASSERT_TRUE(odd.simple) << odd.reason;
  EXPECT_EQ(odd.float_status, (std::vector<std::uint8_t>(7, 2)));
  const auto ints = scan_csv("007\n-0\n+5\n1_0\n1234567890123456789\n123456789012345678\n", "i");
  EXPECT_EQ(ints.int_status, (std::vector<std::uint8_t>{0, 0, 2, 2, 2, 0}));
  EXPECT_EQ(ints.ints[0], 7);
  EXPECT_EQ(ints.ints[5], 123456789012345678);
}

TEST(CsvScan, RefusesUnknownColumnKinds) {
  EXPECT_THROW(scan_csv("1\n", "x"), std::invalid_argument);
  EXPECT_THROW(scan_csv("1\n", ""), std::invalid_argument);
}
