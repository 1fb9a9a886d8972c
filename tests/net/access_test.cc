// Access control of the pose service: token files (server/net/access.h) and
// the server's rules (PoseServer with a token_file), through PoseClient and
// a raw socket for what PoseClient would not send.
#include "server/net/access.h"

#include <arpa/inet.h>
#include <gtest/gtest.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <chrono>
#include <fstream>
#include <memory>
#include <optional>
#include <thread>
#include <vector>

#include "client/pose/pose_client.h"
#include "proto/convert.h"
#include "proto/framing.h"
#include "server/net/pose_server.h"
#include "tests/net/raw_client.h"
#include "tests/proto/fake_pose_service.h"
#include "tests/temp_dir.h"

namespace cvbar {
namespace {

using nettest::FakePoseService;
using nettest::MakeFrame;
using nettest::WaitUntil;
using testing_util::TempDir;

constexpr char kReadToken[] = "read-token-0123456789";
constexpr char kControlToken[] = "control-token-0123456789";

std::string WriteTokens(const TempDir& dir, const std::string& text, mode_t mode = 0600) {
  const std::string path = dir / "tokens";
  std::ofstream(path) << text;
  ::chmod(path.c_str(), mode);
  return path;
}

std::string GoodTokens(const TempDir& dir) {
  return WriteTokens(dir, std::string("# roles\nread ") + kReadToken + " lobby\ncontrol " +
                              kControlToken + "   # operator\n");
}

// ---- token files ----

TEST(TokenFile, ParsesRolesNamesAndComments) {
  TempDir dir;
  Result<TokenTable> t = LoadTokenFile(GoodTokens(dir));
  ASSERT_TRUE(t.ok()) << t.status().ToString();
  ASSERT_EQ(t->tokens.size(), 2u);
  EXPECT_EQ(t->tokens[0].role, Role::kRead);
  EXPECT_EQ(t->tokens[0].token, kReadToken);
  EXPECT_EQ(t->tokens[0].name, "lobby");
  EXPECT_EQ(t->tokens[1].role, Role::kControl);
  EXPECT_EQ(t->tokens[1].name, "");
}

TEST(TokenFile, ErrorsNameFileAndLine) {
  TempDir dir;
  Result<TokenTable> bad_role =
      LoadTokenFile(WriteTokens(dir, "\n# x\nadmin 0123456789abcdefgh\n"));
  ASSERT_FALSE(bad_role.ok());
  EXPECT_EQ(bad_role.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad_role.status().message(),
            dir / "tokens" + ":3: role must be 'read' or 'control', got 'admin'");

  Result<TokenTable> short_token = LoadTokenFile(WriteTokens(dir, "read tiny5\n"));
  ASSERT_FALSE(short_token.ok());
  EXPECT_EQ(short_token.status().message(),
            dir / "tokens" + ":1: token too short (5 characters, need >= 16)");
  EXPECT_EQ(short_token.status().message().find("tiny5"), std::string::npos);  // not echoed

  Result<TokenTable> twice =
      LoadTokenFile(WriteTokens(dir, "read 0123456789abcdefgh\ncontrol 0123456789abcdefgh\n"));
  ASSERT_FALSE(twice.ok());
  EXPECT_EQ(twice.status().message(), dir / "tokens" + ":2: token listed twice");

  EXPECT_FALSE(LoadTokenFile(WriteTokens(dir, "# nothing\n")).ok());
}

TEST(TokenFile, RefusesAFileOthersCanRead) {
  TempDir dir;
  const std::string path = WriteTokens(dir, std::string("read ") + kReadToken + "\n", 0644);
  Result<TokenTable> t = LoadTokenFile(path);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(t.status().message(),
            path + ": mode 0644 lets group or others read it; chmod 600 " + path);
  ::chmod(path.c_str(), 0640);
  EXPECT_FALSE(LoadTokenFile(path).ok());  // group-readable too
  ::chmod(path.c_str(), 0400);
  EXPECT_TRUE(LoadTokenFile(path).ok());
}

TEST(TokenFile, MissingFileIsNotFound) {
  Result<TokenTable> t = LoadTokenFile("/nonexistent/tokens");
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kNotFound);
  EXPECT_EQ(t.status().message(), "/nonexistent/tokens: cannot read the token file");
}

// Issue 16 item 11: one descriptor for the checks and the read.
TEST(TokenFile, RefusesASymlinkEvenToAGoodFile) {
  TempDir dir;
  const std::string good = GoodTokens(dir);
  const std::string link = dir / "link";
  ASSERT_EQ(::symlink(good.c_str(), link.c_str()), 0);
  Result<TokenTable> t = LoadTokenFile(link);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(t.status().message(), link + ": is a symlink; name the token file itself");
}

TEST(TokenFile, RefusesAFileOwnedBySomeoneElse) {
  if (::geteuid() != 0) GTEST_SKIP() << "needs root to give a file away";
  TempDir dir;
  const std::string path = GoodTokens(dir);
  ASSERT_EQ(::chown(path.c_str(), 65534, 65534), 0);
  Result<TokenTable> t = LoadTokenFile(path);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(t.status().message(), path + ": owned by uid 65534, not by this daemon's user (uid 0)");
}

// Item 11 (and 12): never read whole, never hang.
TEST(TokenFile, RefusesDevicesFifosAndHugeFilesWithoutReadingThem) {
  TempDir dir;
  EXPECT_EQ(LoadTokenFile("/dev/zero").status().message(), "/dev/zero: not a regular file");
  const std::string fifo = dir / "fifo";
  ASSERT_EQ(::mkfifo(fifo.c_str(), 0600), 0);
  EXPECT_EQ(LoadTokenFile(fifo).status().message(), fifo + ": not a regular file");
  const std::string huge = WriteTokens(dir, std::string("read ") + kReadToken + "\n");
  ASSERT_EQ(::truncate(huge.c_str(), off_t{1} << 30), 0);  // sparse 1 GiB
  Result<TokenTable> t = LoadTokenFile(huge);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().message(), huge + ": larger than 1048576 bytes, not a token file");
}

TEST(TokenFile, RefusesATokenLongerThanTheLimit) {
  TempDir dir;
  const std::string path =
      WriteTokens(dir, "read " + std::string(kMaxTokenChars, 't') + "\ncontrol " +
                           std::string(kMaxTokenChars + 1, 'u') + "\n");
  Result<TokenTable> t = LoadTokenFile(path);
  ASSERT_FALSE(t.ok());
  EXPECT_EQ(t.status().message(), path + ":2: token too long (257 characters, at most 256)");
}

// Item 11: a presented token longer than any entry may be is refused before
// it is walked against every entry -- even one equal to an entry of a table
// built by hand.
TEST(ConstantTime, MatchTokenRefusesAnOverlongTokenWithoutComparing) {
  TokenTable t;
  const std::string huge(size_t{1} << 20, 'x');
  t.tokens = {{Role::kControl, huge, "huge"}, {Role::kRead, kReadToken, "a"}};
  EXPECT_EQ(MatchToken(t, huge), nullptr);
  EXPECT_EQ(MatchToken(t, std::string(kMaxTokenChars + 1, 'x')), nullptr);
  ASSERT_NE(MatchToken(t, kReadToken), nullptr);
}

TEST(ConstantTime, EqualsIsEquality) {
  EXPECT_TRUE(ConstantTimeEquals("", ""));
  EXPECT_TRUE(ConstantTimeEquals("abcdef", "abcdef"));
  EXPECT_FALSE(ConstantTimeEquals("abcdef", "abcdeg"));
  EXPECT_FALSE(ConstantTimeEquals("abcdef", "bbcdef"));
  EXPECT_FALSE(ConstantTimeEquals("abcdef", "abcde"));  // prefix
  EXPECT_FALSE(ConstantTimeEquals(std::string_view("abc\0", 4), "abc"));
  EXPECT_FALSE(ConstantTimeEquals("", "a"));
}

TEST(ConstantTime, MatchTokenFindsTheEntry) {
  TokenTable t;
  t.tokens = {{Role::kRead, kReadToken, "a"}, {Role::kControl, kControlToken, "b"}};
  ASSERT_NE(MatchToken(t, kControlToken), nullptr);
  EXPECT_EQ(MatchToken(t, kControlToken)->role, Role::kControl);
  EXPECT_EQ(MatchToken(t, kReadToken)->name, "a");
  EXPECT_EQ(MatchToken(t, std::string(kReadToken) + "x"), nullptr);
  EXPECT_EQ(MatchToken(t, ""), nullptr);
}

// ---- the server's rules ----

TEST(Access, NonLoopbackBindWithoutTokensIsRefused) {
  FakePoseService svc;
  PoseServer server(&svc, {.bind_address = "0.0.0.0", .port = 0});
  Status s = server.Start();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("pose_server.token_file: required to bind 0.0.0.0"), std::string::npos)
      << s.message();
  EXPECT_FALSE(server.running());
}

TEST(Access, BadTokenFileFailsStartNamingIt) {
  TempDir dir;
  FakePoseService svc;
  PoseServer::Options o{.bind_address = "0.0.0.0", .port = 0};
  o.token_file = WriteTokens(dir, "read tooshort\n");
  PoseServer server(&svc, o);
  Status s = server.Start();
  EXPECT_EQ(s.code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(s.message(), "pose_server.token_file: " + o.token_file +
                             ":1: token too short (8 characters, need >= 16)");
}

TEST(Access, LoopbackWithoutTokensNeedsNothing) {
  FakePoseService svc;
  PoseServer server(&svc, {.port = 0});
  ASSERT_TRUE(server.Start().ok());
  PoseClient c({.port = server.port()});
  ASSERT_TRUE(c.Connect().ok());
  EXPECT_FALSE(c.server_info().auth_required);
  EXPECT_EQ(c.role(), "control");
  EXPECT_TRUE(c.SetParameter("filter.beta", "2").ok());
}

// A raw cvbar.v1 connection, for an unauthenticated client.
using Raw = nettest::RawClient;

class TokenServer : public ::testing::Test {
 protected:
  void SetUp() override {
    PoseServer::Options o{.bind_address = "0.0.0.0", .port = 0};
    o.token_file = GoodTokens(dir_);
    server_ = std::make_unique<PoseServer>(&svc_, o);
    ASSERT_TRUE(server_->Start().ok());
  }
  PoseClient::Options Client(const std::string& token) {
    return {.host = "127.0.0.1", .port = server_->port(), .token = token};
  }
  TempDir dir_;
  FakePoseService svc_;
  std::unique_ptr<PoseServer> server_;
};

TEST_F(TokenServer, UnauthenticatedQueriesAndSubscribeAreRefused) {
  Raw raw(server_->port());
  ASSERT_TRUE(raw.connected());
  std::optional<v1::Message> hello = raw.Read();
  ASSERT_TRUE(hello && hello->has_hello());
  EXPECT_TRUE(hello->hello().auth_required());  // loopback peers too, on a non-loopback bind
  v1::Message q;
  q.mutable_query()->set_request_id(4);
  q.mutable_query()->mutable_get_pose()->set_name("head");
  ASSERT_TRUE(raw.Send(q));
  std::optional<v1::Message> r = raw.Read();
  ASSERT_TRUE(r && r->has_reply());
  EXPECT_EQ(r->reply().request_id(), 4u);
  ASSERT_TRUE(r->reply().has_error());
  EXPECT_EQ(r->reply().error().code(), v1::ERROR_CODE_UNAUTHENTICATED);
  EXPECT_EQ(svc_.get_pose_calls.load(), 0);
  v1::Message clock;  // ClockSync is a read query like the others
  clock.mutable_query()->set_request_id(5);
  clock.mutable_query()->mutable_clock_sync()->set_client_send_ns(1);
  ASSERT_TRUE(raw.Send(clock));
  std::optional<v1::Message> c = raw.Read();
  ASSERT_TRUE(c && c->has_reply());
  EXPECT_EQ(c->reply().request_id(), 5u);
  ASSERT_TRUE(c->reply().has_error());
  EXPECT_EQ(c->reply().error().code(), v1::ERROR_CODE_UNAUTHENTICATED);
  v1::Message sub;
  sub.mutable_subscribe()->set_client_name("sneaky");
  ASSERT_TRUE(raw.Send(sub));
  std::optional<v1::Message> e = raw.Read();
  ASSERT_TRUE(e && e->has_error());  // fatal
  EXPECT_EQ(e->error().code(), v1::ERROR_CODE_UNAUTHENTICATED);
  EXPECT_FALSE(raw.Read().has_value());           // closed
  EXPECT_EQ(server_->stats().auth_failures, 0u);  // no token was tried
}

TEST_F(TokenServer, ClientWithoutTokenGetsOneLineError) {
  PoseClient c(Client(""));
  Status s = c.Connect();
  EXPECT_EQ(s.code(), StatusCode::kUnauthenticated);
  EXPECT_EQ(s.message(), "cannot connect to 127.0.0.1:" + std::to_string(server_->port()) +
                             ": the server requires a token (--token-file FILE or CVBAR_TOKEN)");
}

TEST_F(TokenServer, WrongTokenIsRefusedAndCounted) {
  PoseClient c(Client("wrong-token-0123456789"));
  Status s = c.Connect();
  EXPECT_EQ(s.code(), StatusCode::kUnauthenticated);
  EXPECT_NE(s.message().find("token not accepted"), std::string::npos) << s.message();
  EXPECT_FALSE(c.connected());
  EXPECT_EQ(server_->stats().auth_failures, 1u);
  DaemonStats st;
  st.server = server_->stats();
  EXPECT_EQ(FlattenStats(st).at("server.auth_failures"), 1.0);
}

TEST_F(TokenServer, FiveWrongTokensCloseTheSession) {
  Raw raw(server_->port());
  ASSERT_TRUE(raw.Read().has_value());  // Hello
  for (int i = 1; i <= 5; ++i) {
    v1::Message q;
    q.mutable_query()->set_request_id(i);
    q.mutable_query()->mutable_authenticate()->set_token("guess-" + std::to_string(i) +
                                                         "-0123456789");
    ASSERT_TRUE(raw.Send(q));
  }
  int replies = 0;
  std::optional<v1::Message> m;
  while ((m = raw.Read()) && m->has_reply()) ++replies;
  ASSERT_TRUE(m.has_value());
  ASSERT_TRUE(m->has_error());  // the fatal Error after the 5th
  EXPECT_EQ(m->error().code(), v1::ERROR_CODE_UNAUTHENTICATED);
  EXPECT_EQ(m->error().message(), "5 wrong tokens: closing the connection");
  EXPECT_LE(replies, 4);  // replies still queued are replaced by the Error
  EXPECT_FALSE(raw.Read().has_value());
  EXPECT_EQ(server_->stats().auth_failures, 5u);
}

TEST_F(TokenServer, ReadTokenStreamsButMayNotChangeTheDaemon) {
  PoseClient c(Client(kReadToken));
  ASSERT_TRUE(c.Connect().ok());
  EXPECT_EQ(c.role(), "read");
  Result<ObjectPose> head = c.GetPose("head");
  EXPECT_TRUE(head.ok()) << head.status().ToString();
  ASSERT_TRUE(c.Subscribe().ok());
  ASSERT_TRUE(WaitUntil([&] { return server_->client_count() == 1; }));
  Result<PoseFrame> f = Status(StatusCode::kDeadlineExceeded, "");
  for (uint64_t seq = 1; seq < 500 && !f.ok(); ++seq) {  // until the Subscribe is in
    server_->Publish(MakeFrame(seq));
    f = c.NextFrame(10);
  }
  ASSERT_TRUE(f.ok()) << f.status().ToString();

  Result<TeachResult> t = c.Teach({.camera = 0, .marker = "head.red"});
  EXPECT_EQ(t.status().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(t.status().message(), "teach: needs a control token, this session has role read");
  Result<Parameter> p = c.SetParameter("filter.beta", "2");
  EXPECT_EQ(p.status().code(), StatusCode::kPermissionDenied);
  EXPECT_EQ(server_->stats().permission_denied, 2u);
  Result<std::vector<Parameter>> list = c.ListParameters();  // reading is allowed
  ASSERT_TRUE(list.ok());
  EXPECT_EQ(list->at(0).value, "40");  // unchanged
  EXPECT_TRUE(c.connected());          // refusals keep the connection
}

TEST_F(TokenServer, ControlTokenMaySetParameters) {
  PoseClient c(Client(kControlToken));
  ASSERT_TRUE(c.Connect().ok());
  EXPECT_EQ(c.role(), "control");
  Result<Parameter> p = c.SetParameter("filter.beta", "2.5");
  ASSERT_TRUE(p.ok()) << p.status().ToString();
  EXPECT_EQ(p->value, "2.5");
  EXPECT_EQ(c.ListParameters()->at(0).value, "2.5");
  Result<Parameter> bad = c.SetParameter("filter.beta", "-1");
  EXPECT_EQ(bad.status().code(), StatusCode::kInvalidArgument);
  EXPECT_EQ(bad.status().message(), "filter.beta = '-1': must be a number >= 0");
  EXPECT_EQ(c.SetParameter("nope", "1").status().code(), StatusCode::kNotFound);
  EXPECT_TRUE(c.Teach({.camera = 0, .marker = "head.red"}).ok());
  EXPECT_EQ(server_->stats().permission_denied, 0u);
}

// Refused queries do not keep an unauthenticated client's slot: it must
// authenticate within hello_timeout_ms of connecting.
TEST(Access, UnauthenticatedClientLeavesAfterTheHelloTimeout) {
  TempDir dir;
  FakePoseService svc;
  PoseServer::Options o{.bind_address = "0.0.0.0", .port = 0, .hello_timeout_ms = 100};
  o.token_file = GoodTokens(dir);
  PoseServer server(&svc, o);
  ASSERT_TRUE(server.Start().ok());
  Raw raw(server.port());
  ASSERT_TRUE(raw.Read().has_value());  // Hello
  std::optional<v1::Message> m;
  for (int i = 1; i < 1000; ++i) {  // a query every few ms, each refused
    v1::Message q;
    q.mutable_query()->set_request_id(i);
    q.mutable_query()->mutable_list_objects();
    ASSERT_TRUE(raw.Send(q));
    m = raw.Read();
    if (!m || !m->has_reply()) break;
    EXPECT_EQ(m->reply().error().code(), v1::ERROR_CODE_UNAUTHENTICATED);
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
  ASSERT_TRUE(m.has_value());
  ASSERT_TRUE(m->has_error());
  EXPECT_EQ(m->error().code(), v1::ERROR_CODE_DEADLINE_EXCEEDED);
  EXPECT_EQ(server.stats().sessions_timed_out, 1u);
}

// Issue 16 item 2: with tokens, only a successful Authenticate clears the
// hello deadline. Four clients that each sent one empty frame (or a body the
// server does not take) used to hold a max_clients 4 daemon forever.
TEST(Access, EmptyFramesAndUnknownMessagesDoNotHoldASlot) {
  TempDir dir;
  FakePoseService svc;
  PoseServer::Options o{.bind_address = "0.0.0.0",
                        .port = 0,
                        .max_clients = 4,
                        .linger_ms = 100,
                        .hello_timeout_ms = 300};
  o.token_file = GoodTokens(dir);
  PoseServer server(&svc, o);
  ASSERT_TRUE(server.Start().ok());
  std::vector<std::unique_ptr<Raw>> squatters;
  for (int i = 0; i < 4; ++i) {
    squatters.push_back(std::make_unique<Raw>(server.port()));
    if (i % 2 == 0) {
      ASSERT_TRUE(squatters.back()->Send(std::string_view("\0", 1)));  // an empty frame
    } else {
      v1::Message stray;  // a server-to-client body
      stray.mutable_descriptions()->set_version(1);
      ASSERT_TRUE(squatters.back()->Send(stray));
    }
  }
  for (auto& s : squatters) {
    std::optional<v1::Message> err = s->ReadUntil(v1::Message::kError);
    ASSERT_TRUE(err.has_value());
    EXPECT_EQ(err->error().code(), v1::ERROR_CODE_DEADLINE_EXCEEDED);
  }
  EXPECT_EQ(server.stats().sessions_timed_out, 4u);
  ASSERT_TRUE(WaitUntil([&] { return server.client_count() == 0; }));
  PoseClient real({.host = "127.0.0.1", .port = server.port(), .token = kReadToken});
  Status s = real.Connect();
  EXPECT_TRUE(s.ok()) << s.ToString();
  EXPECT_EQ(real.role(), "read");
}

TEST(ClientToken, ReadsTheFirstTokenOfAFile) {
  TempDir dir;
  std::ofstream(dir / "t1") << "# c\n\ncontrol abcdefghijklmnopqr op\nread zzz\n";
  std::ofstream(dir / "t2") << "  bare-token-0123456789  \n";
  std::ofstream(dir / "t3") << "# only a comment\n";
  EXPECT_EQ(*ReadClientToken(dir / "t1"), "abcdefghijklmnopqr");
  EXPECT_EQ(*ReadClientToken(dir / "t2"), "bare-token-0123456789");
  EXPECT_EQ(ReadClientToken(dir / "t3").status().message(), dir / "t3" + ": no token in it");
  EXPECT_EQ(ReadClientToken(dir / "none").status().code(), StatusCode::kNotFound);
  ::setenv("CVBAR_TOKEN", "from-env-0123456789", 1);
  EXPECT_EQ(*ReadClientToken(""), "from-env-0123456789");
  ::unsetenv("CVBAR_TOKEN");
  EXPECT_EQ(*ReadClientToken(""), "");
}

}  // namespace
}  // namespace cvbar
