// Log guards for peer-supplied text (issue 16 item 9): escaping and the
// per-key rate limit.
#include "server/base/log.h"

#include <gtest/gtest.h>

#include <string>

namespace cvbar {
namespace {

constexpr int64_t kSecond = 1'000'000'000;

TEST(LogEscape, ControlCharactersQuotesAndBackslashesBecomeEscapes) {
  EXPECT_EQ(LogEscape("lobby-display 2"), "lobby-display 2");
  EXPECT_EQ(LogEscape("a\nb"), "a\\x0ab");
  EXPECT_EQ(LogEscape("x\r\n[0.000 info net] forged"), "x\\x0d\\x0a[0.000 info net] forged");
  EXPECT_EQ(LogEscape("\x1b[31mred"), "\\x1b[31mred");
  EXPECT_EQ(LogEscape(std::string("nul\0x", 5)), "nul\\x00x");
  EXPECT_EQ(LogEscape("it's"), "it\\'s");
  EXPECT_EQ(LogEscape("a\\x0ab"), "a\\\\x0ab");  // an escape-looking input stays distinct
  EXPECT_EQ(LogEscape("\xc3\xa9"), "\\xc3\\xa9");
}

TEST(LogEscape, LongInputIsCutAndSaysHowLong) {
  EXPECT_EQ(LogEscape(std::string(10, 'a'), 4), "aaaa...(10 bytes)");
  const std::string huge(1 << 20, '\n');
  EXPECT_LE(LogEscape(huge).size(), 4u * 64 + 24);
}

TEST(LogRateLimiter, BurstThenOneLinePerInterval) {
  LogRateLimiter limit(3, kSecond);
  int64_t t = 5 * kSecond;
  for (int i = 0; i < 3; ++i) EXPECT_TRUE(limit.Allow("10.0.0.1", t));
  EXPECT_FALSE(limit.Allow("10.0.0.1", t));
  EXPECT_FALSE(limit.Allow("10.0.0.1", t + kSecond / 2));
  EXPECT_TRUE(limit.Allow("10.0.0.2", t));  // another key has its own budget
  uint64_t withheld = 99;
  EXPECT_TRUE(limit.Allow("10.0.0.1", t + kSecond, &withheld));
  EXPECT_EQ(withheld, 2u);  // the two refused lines, reported with this one
  EXPECT_TRUE(limit.Allow("10.0.0.1", t + 10 * kSecond, &withheld));
  EXPECT_EQ(withheld, 0u);
}

// The old "once per peer" table stopped limiting after 4096 peers: every
// line from a 4097th address was logged. Now the table stays bounded and
// new keys share one overflow budget while it is full.
TEST(LogRateLimiter, ManyKeysStayBoundedAndLimited) {
  LogRateLimiter once(1, 60 * kSecond, /*max_keys=*/100);
  const int64_t t = kSecond;
  for (int i = 0; i < 100; ++i) EXPECT_TRUE(once.Allow("peer" + std::to_string(i), t));
  EXPECT_EQ(once.keys(), 100u);
  int allowed = 0;
  for (int i = 100; i < 10'000; ++i) allowed += once.Allow("peer" + std::to_string(i), t) ? 1 : 0;
  EXPECT_EQ(allowed, 1);  // the overflow budget's one line
  EXPECT_EQ(once.keys(), 100u);
  for (int i = 0; i < 100; ++i) EXPECT_FALSE(once.Allow("peer" + std::to_string(i), t));
  // A minute later every bucket is full again: the table makes room.
  EXPECT_TRUE(once.Allow("peer-new", t + 61 * kSecond));
  EXPECT_LE(once.keys(), 100u);
}

}  // namespace
}  // namespace cvbar
