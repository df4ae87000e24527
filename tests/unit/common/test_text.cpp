// printable_text: what it returns always passes the contract's string rule.
#include <gtest/gtest.h>

#include "ttvla/common/text.h"

using ttvla::printable_text;

TEST(PrintableText, ControlCharactersBecomeSpacesAndInvalidBytesQuestionMarks) {
  EXPECT_EQ(printable_text("Traceback:\n  File \"x\"\tline 3\r\n", 100), "Traceback:   File \"x\" line 3  ");
  EXPECT_EQ(printable_text(std::string("a\xff" "b\xc0\x80" "c", 6), 100), "a?b??c");
  EXPECT_EQ(printable_text("\xed\xa0\x80", 100), "???") << "a surrogate is not UTF-8";
}

TEST(PrintableText, CutsAtACharacterBoundary) {
  const std::string text = "ab\xc3\xa9\xe2\x82\xac";  // a b e-acute euro
  EXPECT_EQ(printable_text(text, 3), "ab");
  EXPECT_EQ(printable_text(text, 4), "ab\xc3\xa9");
  EXPECT_EQ(printable_text(text, 6), "ab\xc3\xa9");
  EXPECT_EQ(printable_text(text, 7), text);
  EXPECT_EQ(printable_text("", 5), "");
}
