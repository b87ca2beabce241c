// SPDX-License-Identifier: Apache-2.0
// The control socket's line framing, byte by byte and in chunks: lines cut at '\n', CR LF
// accepted, an oversized line reported once and skipped to its end, the next line intact.
#include "joule/daemon/line_framer.hpp"

#include <gtest/gtest.h>

#include <random>
#include <vector>

#include "seed.hpp"

namespace joule::daemon {
namespace {

struct Collected {
  std::vector<std::string> lines;
  int oversized = 0;
};

bool feed(LineFramer& f, std::string_view data, Collected& c) {
  return f.feed(
      data,
      [&](std::string_view line) {
        c.lines.emplace_back(line);
        return true;
      },
      [&] {
        ++c.oversized;
        c.lines.emplace_back("<oversized>");
        return true;
      });
}

TEST(LineFramer, cuts_lines_across_chunks_and_drops_the_carriage_return) {
  LineFramer f(100);
  Collected c;
  feed(f, "{\"a\":1}\n{\"b\"", c);
  feed(f, ":2}\r\n\n", c);
  feed(f, "tail", c);
  ASSERT_EQ(c.lines.size(), 3U);
  EXPECT_EQ(c.lines[0], "{\"a\":1}");
  EXPECT_EQ(c.lines[1], "{\"b\":2}");
  EXPECT_EQ(c.lines[2], "");
  EXPECT_EQ(f.buffered(), 4U) << "an unfinished line waits for its newline";
}

TEST(LineFramer, an_oversized_line_is_reported_once_and_the_next_one_is_read) {
  LineFramer f(10);
  Collected c;
  feed(f, "0123456789", c);  // exactly the limit: fine so far
  EXPECT_EQ(c.oversized, 0);
  feed(f, "A", c);  // one over
  EXPECT_EQ(c.oversized, 1);
  EXPECT_TRUE(f.discarding());
  feed(f, std::string(5000, 'x'), c);  // still the same line: nothing more, nothing kept
  EXPECT_EQ(c.oversized, 1);
  EXPECT_EQ(f.buffered(), 0U);
  feed(f, "yyy\nok\n", c);
  ASSERT_EQ(c.lines.size(), 2U);
  EXPECT_EQ(c.lines[1], "ok");
  // Over the limit inside one chunk, with its newline there too.
  feed(f, std::string(11, 'z') + "\nfine\n", c);
  ASSERT_EQ(c.lines.size(), 4U);
  EXPECT_EQ(c.lines[2], "<oversized>");
  EXPECT_EQ(c.lines[3], "fine");
  // Exactly the limit with its newline is a line.
  feed(f, "0123456789\n", c);
  EXPECT_EQ(c.lines.back(), "0123456789");
}

TEST(LineFramer, a_callback_that_stops_the_feed_stops_it_there) {
  LineFramer f(100);
  int seen = 0;
  const bool alive = f.feed(
      "a\nb\nc\n", [&](std::string_view) { return ++seen < 2; }, [] { return true; });
  EXPECT_FALSE(alive);
  EXPECT_EQ(seen, 2);
}

TEST(LineFramer, any_chunking_of_the_same_bytes_gives_the_same_lines) {
  const std::uint64_t seed = joule::testing::test_seed("line_framer_chunks");
  std::mt19937_64 rng(seed);
  for (int round = 0; round < 200; ++round) {
    std::string stream;
    const int n = static_cast<int>(rng() % 20);
    for (int i = 0; i < n; ++i) {
      stream += std::string(rng() % 40, static_cast<char>('a' + rng() % 26));
      stream += rng() % 5 == 0 ? "\r\n" : "\n";
    }
    LineFramer whole(32), pieces(32);
    Collected a, b;
    feed(whole, stream, a);
    for (std::size_t at = 0; at < stream.size();) {
      const std::size_t len = std::min<std::size_t>(1 + rng() % 7, stream.size() - at);
      feed(pieces, std::string_view(stream).substr(at, len), b);
      at += len;
    }
    ASSERT_EQ(a.lines, b.lines) << "seed " << seed << " round " << round;
  }
}

}  // namespace
}  // namespace joule::daemon
