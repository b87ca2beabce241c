// SPDX-License-Identifier: Apache-2.0
// Watching clients: each event to every watcher as an answer to its own request; the status at
// the shortest period asked for; a watcher gone gets nothing more.
#include "joule/daemon/watchers.hpp"

#include <gtest/gtest.h>

#include <vector>

namespace joule::daemon {
namespace {

using namespace std::chrono_literals;
using Json = nlohmann::json;

TEST(Watchers, every_event_reaches_every_watcher_under_its_own_request_id) {
  std::vector<std::pair<ClientId, Json>> sent;
  Watchers w([&](ClientId c, const std::string& line) { sent.emplace_back(c, Json::parse(line)); });
  w.broadcast({{"event", "enabled"}});
  EXPECT_TRUE(sent.empty()) << "nobody watches";
  w.watch(7, 1, 200ms);
  w.watch(8, "x", 50ms);
  w.broadcast({{"event", "enabled"}, {"axis", "lift"}});
  ASSERT_EQ(sent.size(), 2U);
  EXPECT_EQ(sent[0].first, 7U);
  EXPECT_EQ(sent[0].second["id"], 1);
  EXPECT_EQ(sent[0].second["event"], "enabled");
  EXPECT_EQ(sent[1].second["id"], "x");
  w.unwatch(8);
  w.broadcast({{"event", "fault"}});
  EXPECT_EQ(sent.size(), 3U);
  EXPECT_EQ(sent.back().first, 7U);
}

TEST(Watchers, the_status_is_due_at_the_shortest_period_asked_for) {
  Watchers w([](ClientId, const std::string&) {});
  Watchers::Clock::time_point t{};
  EXPECT_FALSE(w.status_due(t)) << "nobody watches";
  w.watch(7, 1, 200ms);
  w.watch(8, 2, 50ms);
  EXPECT_TRUE(w.status_due(t));
  EXPECT_FALSE(w.status_due(t + 49ms));
  EXPECT_TRUE(w.status_due(t + 50ms));
  w.unwatch(8);
  EXPECT_FALSE(w.status_due(t + 99ms));  // due at 100 ms, from the 50 ms period set before
  EXPECT_TRUE(w.status_due(t + 100ms));
  EXPECT_FALSE(w.status_due(t + 299ms));  // now every 200 ms
  EXPECT_TRUE(w.status_due(t + 300ms));
  // A watcher joining with a short period does not wait for the long one's next status.
  w.watch(7, 1, 60000ms);
  EXPECT_TRUE(w.status_due(t + 301ms));
  EXPECT_FALSE(w.status_due(t + 400ms));
  w.watch(9, 3, 50ms);
  EXPECT_TRUE(w.status_due(t + 401ms));
  EXPECT_TRUE(w.status_due(t + 451ms));
}

}  // namespace
}  // namespace joule::daemon
