// Transport security end to end (docs/security.md), with real rtdiff-coordinator and rtdiff-worker
// processes on loopback and certificates made by deploy/make_certs.sh: mTLS for workers with
// SPIFFE identities, the plaintext-only-on-loopback rule, the health-only port, and certificate
// rotation without a restart. Every wait is bounded.
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <memory>
#include <regex>
#include <string>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"
#include "client/lib/synthesis_client.h"
#include "common/runtime/child_process.h"
#include "rtdiff/v1/synthesis.grpc.pb.h"
#include "rtdiff/v1/worker.grpc.pb.h"
#include "tests/support/checkpoint_fixture.h"
#include "tests/support/probes.h"
#include "tests/support/scratch_dir.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;
using std::chrono::milliseconds;
using std::chrono::seconds;

const std::string kCoordinator = RTDIFF_COORDINATOR_BINARY;
const std::string kWorkerBinary = RTDIFF_WORKER_BINARY;
const std::string kRtdiff = RTDIFF_CLI_BINARY;
const std::string kMakeCerts = std::string(RTDIFF_SOURCE_DIR) + "/deploy/make_certs.sh";

std::string Slurp(const std::string& path) {
  std::ifstream in(path);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

// The value of a sample line (`name{labels}`) in a scrape; 0 when absent (a counter never hit).
double Sample(const std::string& scrape, const std::string& sample) {
  const size_t at = scrape.find("\n" + sample + " ");
  if (at == std::string::npos) return 0;
  return std::stod(scrape.substr(at + sample.size() + 2));
}

// Runs a program to completion (bounded, 60 s); its exit code and everything it wrote.
struct ProcessRun {
  int code = -1;
  std::string output;
};
ProcessRun RunToEnd(const std::string& binary, const std::vector<std::string>& args,
                    const std::string& log) {
  ChildProcess p(binary, args, log);
  ProcessRun run;
  const auto deadline = std::chrono::steady_clock::now() + seconds(60);
  while (std::chrono::steady_clock::now() < deadline) {
    const std::string line = p.ReadLine(milliseconds(100));
    if (!line.empty()) run.output += line + "\n";
    if ((run.code = p.Wait(milliseconds(0))) >= 0) break;
  }
  run.output += p.Stderr();
  return run;
}

constexpr char kTrainerToken[] = "trainer-0123456789abcdef";
constexpr char kAnalystToken[] = "analyst-fedcba9876543210";
constexpr char kFloodToken[] = "flood-00112233445566778899";

class TransportSecurityTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    root_ = new testing::ScratchDir("transport_security");
    // Two CAs: "ca" (the cluster's) and "other" (a stranger's), each with its own leaves.
    for (const char* dir : {"ca", "other"}) {
      const ProcessRun made = RunToEnd(
          "/bin/bash",
          {kMakeCerts, Path(dir), "--worker", "w1", "--worker", "w2", "--client", "trainer"},
          Path(absl::StrCat(dir, ".log")));
      ASSERT_EQ(made.code, 0) << made.output;
    }
    testing::TinyCheckpointOptions ckpt;
    ckpt.seed = 1;
    ASSERT_TRUE(testing::MakeTinyCheckpoint(Path("repo/tiny/1"), ckpt).ok());
    ckpt.seed = 2;
    ASSERT_TRUE(testing::MakeTinyCheckpoint(Path("repo/other/1"), ckpt).ok());
    // Two clients: trainer may read tiny, one call at a time; analyst may read other.
    std::ofstream(Path("tokens")) << "# clients\n"
                                  << "trainer " << kTrainerToken << " models=tiny quota=1\n"
                                  << "analyst " << kAnalystToken << " models=other quota=2\n"
                                  << "flood " << kFloodToken << " models=tiny quota=8\n";
    std::ofstream(Path("trainer.token")) << kTrainerToken << "\n";
    std::ofstream(Path("analyst.token")) << kAnalystToken;
    std::ofstream(Path("wrong.token")) << "not-a-token-of-this-coordinator";
    for (const char* secret : {"tokens", "trainer.token", "analyst.token", "wrong.token"}) {
      fs::permissions(Path(secret), fs::perms::owner_read | fs::perms::owner_write);
    }
  }
  static void TearDownTestSuite() { delete root_; }
  static std::string Path(const std::string& name) { return root_->Path(name); }
  // The three TLS flags for the leaf `name` of CA directory `ca_dir`.
  static std::vector<std::string> TlsFlags(const std::string& ca_dir, const std::string& name) {
    return {"--tls-cert", Path(ca_dir + "/" + name + ".pem"),
            "--tls-key",  Path(ca_dir + "/" + name + ".key"),
            "--tls-ca",   Path(ca_dir + "/ca.pem")};
  }
  static TransportOptions Transport(const std::string& ca_dir, const std::string& name) {
    TransportOptions t;
    t.tls_cert = Path(ca_dir + "/" + name + ".pem");
    t.tls_key = Path(ca_dir + "/" + name + ".key");
    t.tls_ca = Path(ca_dir + "/ca.pem");
    return t;
  }

  void TearDown() override {
    workers_.clear();
    coordinator_.reset();
  }

  // A TLS coordinator on 127.0.0.1 with its certificate from `cert_dir` (default the cluster CA's)
  // and metrics and health ports; reads the ports it prints.
  void StartCoordinator(const std::vector<std::string>& tls, const std::string& tag = "c") {
    std::vector<std::string> args{
        "--listen", "127.0.0.1:0",      "--model-repo", Path("repo"),      "--heartbeat-ms",
        "500",      "--metrics-listen", "127.0.0.1:0",  "--health-listen", "127.0.0.1:0"};
    args.insert(args.end(), tls.begin(), tls.end());
    coordinator_log_ = Path(tag + "-coordinator.log");
    coordinator_ = std::make_unique<ChildProcess>(kCoordinator, args, coordinator_log_);
    std::smatch m;
    const std::string listening =
        coordinator_->ReadLineStartingWith("rtdiff-coordinator listening", seconds(30));
    ASSERT_TRUE(std::regex_search(listening, m, std::regex(R"(:(\d+)$)")))
        << coordinator_->Stderr();
    target_ = absl::StrCat("127.0.0.1:", m[1].str());
    const std::string metrics = coordinator_->ReadLineStartingWith("metrics on", seconds(10));
    ASSERT_TRUE(std::regex_search(metrics, m, std::regex(R"(:(\d+)$)"))) << metrics;
    metrics_port_ = std::stoi(m[1].str());
    const std::string health = coordinator_->ReadLineStartingWith("health on", seconds(10));
    ASSERT_TRUE(std::regex_search(health, m, std::regex(R"(:(\d+)$)"))) << health;
    health_target_ = absl::StrCat("127.0.0.1:", m[1].str());
  }

  // Starts a worker with `tls` flags, claiming --worker-id claimed-<claim> (default: the tag);
  // returns it without waiting for anything.
  ChildProcess& StartWorker(const std::vector<std::string>& tls, const std::string& tag,
                            const std::string& claim = "", const std::string& target = "") {
    std::vector<std::string> args{"--coordinator", target.empty() ? target_ : target,
                                  "--threads",     "1",
                                  "--slots",       "1",
                                  "--cache-dir",   Path("cache-" + tag),
                                  "--worker-id",   "claimed-" + (claim.empty() ? tag : claim)};
    args.insert(args.end(), tls.begin(), tls.end());
    workers_.push_back(
        std::make_unique<ChildProcess>(kWorkerBinary, args, Path(tag + "-worker.log")));
    return *workers_.back();
  }

  std::string Metrics() const { return testing::HttpGet(metrics_port_, "/metrics"); }
  bool RefusalsReach(const std::string& reason, const std::string& service, double n) const {
    const std::string sample = absl::StrCat("rtdiff_auth_refused_total{reason=\"", reason,
                                            "\",service=\"", service, "\"}");
    return testing::WaitFor([&] { return Sample(Metrics(), sample) >= n; });
  }

  // A raw channel to the coordinator that trusts `ca_pem_path` and shows no certificate.
  std::shared_ptr<grpc::Channel> ChannelWithoutCertificate(const std::string& ca_pem_path) const {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = Slurp(ca_pem_path);
    return grpc::CreateChannel(target_, grpc::SslCredentials(ssl));
  }

  // The code of a ListModels call on `channel` (no token, 5 s deadline).
  static grpc::StatusCode ListModelsCode(const std::shared_ptr<grpc::Channel>& channel) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + seconds(5));
    v1::ListModelsResponse models;
    return v1::SynthesisService::NewStub(channel)
        ->ListModels(&context, v1::ListModelsRequest(), &models)
        .error_code();
  }

  // FetchCheckpoint of some digest through `stub`: the status it ends with (no chunk expected).
  static grpc::Status Fetch(v1::WorkerGateway::Stub& stub) {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + seconds(10));
    v1::FetchCheckpointRequest request;
    request.set_digest("0000");
    auto reader = stub.FetchCheckpoint(&context, request);
    v1::CheckpointChunk chunk;
    EXPECT_FALSE(reader->Read(&chunk));
    return reader->Finish();
  }

  static RemoteSynthesisRequest Request(int64_t n) {
    RemoteSynthesisRequest r;
    r.model = "tiny";
    r.num_transitions = n;
    r.seed = 3;
    r.options.ood_truncation = false;
    r.options.sampling_steps = 4;
    return r;
  }

  static testing::ScratchDir* root_;
  std::unique_ptr<ChildProcess> coordinator_;
  std::vector<std::unique_ptr<ChildProcess>> workers_;
  std::string coordinator_log_, target_, health_target_;
  int metrics_port_ = 0;
};

testing::ScratchDir* TransportSecurityTest::root_ = nullptr;

TEST_F(TransportSecurityTest, PlaintextBeyondLoopbackIsRefusedInOneLineUnlessInsecure) {
  ProcessRun run = RunToEnd(kCoordinator, {"--listen", "0.0.0.0:0", "--model-repo", Path("repo")},
                            Path("plain-coordinator.log"));
  EXPECT_EQ(run.code, 2) << run.output;
  EXPECT_NE(run.output.find("--listen 0.0.0.0:0 is not a loopback address and no TLS is "
                            "configured: give --tls-cert, --tls-key and --tls-ca, or --insecure"),
            std::string::npos)
      << run.output;

  run = RunToEnd(kWorkerBinary, {"--coordinator", "10.255.255.1:50051"}, Path("plain-worker.log"));
  EXPECT_EQ(run.code, 2) << run.output;
  EXPECT_NE(run.output.find("--coordinator 10.255.255.1:50051 is not a loopback address"),
            std::string::npos)
      << run.output;

  run = RunToEnd(kRtdiff,
                 {"synthesize", "--server", "10.255.255.1:50051", "--model", "tiny",
                  "--num-transitions", "10", "--out", Path("never.hdf5")},
                 Path("plain-cli.log"));
  EXPECT_NE(run.code, 0) << run.output;
  EXPECT_NE(run.output.find("is not a loopback address"), std::string::npos) << run.output;

  // Half the TLS flags, or a file that is not PEM: usage errors naming the flag.
  run = RunToEnd(kCoordinator,
                 {"--listen", "127.0.0.1:0", "--model-repo", Path("repo"), "--tls-cert",
                  Path("ca/coordinator.pem")},
                 Path("half-coordinator.log"));
  EXPECT_EQ(run.code, 2) << run.output;
  EXPECT_NE(run.output.find("--tls-key is missing"), std::string::npos) << run.output;
  run = RunToEnd(kCoordinator,
                 {"--listen", "127.0.0.1:0", "--model-repo", Path("repo"), "--tls-cert",
                  Path("ca/coordinator.pem"), "--tls-key", Path("ca/coordinator.pem"), "--tls-ca",
                  Path("ca/ca.pem")},
                 Path("swapped-coordinator.log"));
  EXPECT_EQ(run.code, 2) << run.output;
  EXPECT_NE(
      run.output.find("--tls-key " + Path("ca/coordinator.pem") + ": holds no PEM PRIVATE KEY"),
      std::string::npos)
      << run.output;

  // --insecure serves plaintext on any address, and says so.
  coordinator_ = std::make_unique<ChildProcess>(
      kCoordinator,
      std::vector<std::string>{"--listen", "0.0.0.0:0", "--model-repo", Path("repo"), "--insecure"},
      Path("insecure-coordinator.log"));
  const std::string listening =
      coordinator_->ReadLineStartingWith("rtdiff-coordinator listening", seconds(30));
  ASSERT_NE(listening, "") << coordinator_->Stderr();
  EXPECT_NE(coordinator_->ReadLineStartingWith("plaintext gRPC (--insecure)", seconds(10)), "");
  // ... to clients, but never to workers off loopback: a plaintext worker is whoever it claims.
  const std::string port = listening.substr(listening.rfind(':') + 1);
  const std::string outside = testing::NonLoopbackAddress();
  if (outside.empty()) GTEST_SKIP() << "this machine has no non-loopback IPv4 address";
  ChildProcess& remote =
      StartWorker({"--insecure"}, "remote-plain", "", absl::StrCat(outside, ":", port));
  ChildProcess& local = StartWorker({}, "local-plain", "", absl::StrCat("127.0.0.1:", port));
  EXPECT_NE(local.ReadLineStartingWith("rtdiff-worker", seconds(30)), "") << local.Stderr();
  EXPECT_EQ(remote.ReadLineStartingWith("rtdiff-worker", milliseconds(1500)), "");
  EXPECT_TRUE(testing::WaitFor([&] {
    return remote.Stderr().find("workers may connect only from loopback") != std::string::npos;
  })) << remote.Stderr();
}

TEST_F(TransportSecurityTest, AWorkerWithItsCertificateServesATlsClientAndIsKnownByItsSpiffeId) {
  StartCoordinator(TlsFlags("ca", "coordinator"));
  ChildProcess& worker = StartWorker(TlsFlags("ca", "worker-w1"), "good");
  const std::string line = worker.ReadLineStartingWith("rtdiff-worker", seconds(30));
  ASSERT_NE(line.find("registered with"), std::string::npos) << line << worker.Stderr();
  // Its id is the certificate's SPIFFE ID with the id it claimed ("claimed-good").
  EXPECT_TRUE(testing::WaitFor([&] {
    return Slurp(coordinator_log_)
               .find("worker spiffe://rtdiff/worker/w1#claimed-good registered") !=
           std::string::npos;
  })) << Slurp(coordinator_log_);
  // Another certificate's worker claiming the same id gets a registration of its own instead of
  // replacing the first.
  ChildProcess& impostor = StartWorker(TlsFlags("ca", "worker-w2"), "impostor", "good");
  ASSERT_NE(impostor.ReadLineStartingWith("rtdiff-worker", seconds(30)), "") << impostor.Stderr();
  EXPECT_TRUE(testing::WaitFor([&] { return Sample(Metrics(), "rtdiff_workers_connected") == 2; }))
      << Slurp(coordinator_log_);
  EXPECT_EQ(Slurp(coordinator_log_).find("replaced"), std::string::npos);

  auto client = SynthesisClient::Create(target_, Transport("ca", "client-trainer"));
  ASSERT_TRUE(client.ok()) << client.status();
  auto batch = (*client)->SynthesizeAll(Request(300), seconds(120));
  ASSERT_TRUE(batch.ok()) << batch.status();
  EXPECT_EQ(batch->size(), 300);
  for (float v : batch->observations.data) ASSERT_TRUE(std::isfinite(v));

  // The same request again gives the same bytes (TLS changes nothing in the stream).
  auto again = (*client)->SynthesizeAll(Request(300), seconds(120));
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(again->observations.data, batch->observations.data);
  EXPECT_EQ(again->actions.data, batch->actions.data);

  // A plaintext channel to the TLS port gets nowhere.
  EXPECT_EQ(ListModelsCode(grpc::CreateChannel(target_, grpc::InsecureChannelCredentials())),
            grpc::StatusCode::UNAVAILABLE);
}

TEST_F(TransportSecurityTest, WorkersWithoutAWorkerCertificateFromTheCaAreRefused) {
  StartCoordinator(TlsFlags("ca", "coordinator"));
  // A client identity from the right CA: the handshake passes, the gateway says no.
  ChildProcess& client_cert = StartWorker(TlsFlags("ca", "client-trainer"), "client-cert");
  // A worker identity from another CA: the handshake fails (and the worker cannot verify the
  // coordinator either).
  ChildProcess& stranger = StartWorker(TlsFlags("other", "worker-w1"), "stranger");
  // Plaintext to the TLS port.
  ChildProcess& plain = StartWorker({}, "plain");
  EXPECT_TRUE(RefusalsReach("permission_denied", "worker_gateway", 1)) << Metrics();

  // No certificate at all, by hand: Connect and FetchCheckpoint are UNAUTHENTICATED.
  auto channel = ChannelWithoutCertificate(Path("ca/ca.pem"));
  auto stub = v1::WorkerGateway::NewStub(channel);
  {
    const grpc::Status status = Fetch(*stub);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAUTHENTICATED) << status.error_message();
  }
  {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + seconds(10));
    auto stream = stub->Connect(&context);
    v1::WorkerMessage hello;
    hello.mutable_register_()->set_worker_id("sneaky");
    stream->Write(hello);
    v1::CoordinatorMessage reply;
    EXPECT_FALSE(stream->Read(&reply));
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  EXPECT_TRUE(RefusalsReach("unauthenticated", "worker_gateway", 2)) << Metrics();

  // A valid worker certificate whose identity has no registered worker cannot fetch checkpoints.
  {
    grpc::SslCredentialsOptions ssl;
    ssl.pem_root_certs = Slurp(Path("ca/ca.pem"));
    ssl.pem_cert_chain = Slurp(Path("ca/worker-w2.pem"));
    ssl.pem_private_key = Slurp(Path("ca/worker-w2.key"));
    auto w2 = v1::WorkerGateway::NewStub(grpc::CreateChannel(target_, grpc::SslCredentials(ssl)));
    const grpc::Status status = Fetch(*w2);
    EXPECT_EQ(status.error_code(), grpc::StatusCode::PERMISSION_DENIED) << status.error_message();
    EXPECT_NE(status.error_message().find("no registered worker"), std::string::npos)
        << status.error_message();
  }

  // None of the three ever registered; the coordinator has no worker.
  for (ChildProcess* w : {&client_cert, &stranger, &plain}) {
    EXPECT_EQ(w->ReadLineStartingWith("rtdiff-worker", milliseconds(500)), "") << w->Stderr();
    EXPECT_TRUE(w->running());
  }
  EXPECT_EQ(Sample(Metrics(), "rtdiff_workers_connected"), 0);
  EXPECT_NE(client_cert.Stderr().find("PERMISSION_DENIED"), std::string::npos);
}

TEST_F(TransportSecurityTest, AWorkerIdentityMayNotCallSynthesisService) {
  StartCoordinator(TlsFlags("ca", "coordinator"));
  auto client = SynthesisClient::Create(target_, Transport("ca", "worker-w2"));
  ASSERT_TRUE(client.ok());
  auto models = (*client)->ListModels(seconds(10));
  EXPECT_EQ(models.status().code(), absl::StatusCode::kPermissionDenied) << models.status();
  EXPECT_NE(models.status().message().find("spiffe://rtdiff/worker/w2 is a worker identity"),
            absl::string_view::npos);
  auto batch = (*client)->SynthesizeAll(Request(10), seconds(10));
  EXPECT_EQ(batch.status().code(), absl::StatusCode::kPermissionDenied) << batch.status();
  EXPECT_TRUE(RefusalsReach("permission_denied", "synthesis", 2)) << Metrics();
  // A client that shows no certificate may (tokens, not certificates, authenticate clients).
  auto anonymous = v1::SynthesisService::NewStub(ChannelWithoutCertificate(Path("ca/ca.pem")));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + seconds(10));
  v1::ListModelsResponse list;
  const grpc::Status status = anonymous->ListModels(&context, v1::ListModelsRequest(), &list);
  EXPECT_TRUE(status.ok()) << status.error_message();
  EXPECT_EQ(list.models_size(), 2);  // tiny and other
}

TEST_F(TransportSecurityTest, ClientsNeedAValidTokenForTheirModelsAndStayWithinTheirQuota) {
  std::vector<std::string> flags = TlsFlags("ca", "coordinator");
  flags.insert(flags.end(), {"--auth-tokens", Path("tokens")});
  StartCoordinator(flags, "tokens");
  ChildProcess& worker = StartWorker(TlsFlags("ca", "worker-w1"), "tokens");
  ASSERT_NE(worker.ReadLineStartingWith("rtdiff-worker", seconds(30)), "") << worker.Stderr();
  auto client = [&](const std::string& token_file) {
    auto c = SynthesisClient::Create(target_, Transport("ca", "client-trainer"),
                                     token_file.empty() ? "" : Path(token_file));
    EXPECT_TRUE(c.ok()) << c.status();
    return std::move(c).value();
  };

  // No token, or one the file does not hold: UNAUTHENTICATED.
  for (const std::string file : {"", "wrong.token"}) {
    auto models = client(file)->ListModels(seconds(10));
    EXPECT_EQ(models.status().code(), absl::StatusCode::kUnauthenticated)
        << file << ": " << models.status();
  }
  EXPECT_TRUE(RefusalsReach("unauthenticated", "synthesis", 2)) << Metrics();

  // A token sees and reads only its models.
  auto analyst = client("analyst.token");
  auto listed = analyst->ListModels(seconds(10));
  ASSERT_TRUE(listed.ok()) << listed.status();
  ASSERT_EQ(listed->size(), 1u);
  EXPECT_EQ(listed->front().name, "other");
  EXPECT_EQ(analyst->GetModel("tiny", seconds(10)).status().code(),
            absl::StatusCode::kPermissionDenied);
  auto denied = analyst->SynthesizeAll(Request(10), seconds(10));
  EXPECT_EQ(denied.status().code(), absl::StatusCode::kPermissionDenied) << denied.status();
  EXPECT_NE(denied.status().message().find("client analyst may not read model 'tiny'"),
            absl::string_view::npos);

  // trainer's quota is one call: hold one (read one message, then stop reading) and the next is
  // RESOURCE_EXHAUSTED, while analyst is still served.
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = Slurp(Path("ca/ca.pem"));
  auto stub =
      v1::SynthesisService::NewStub(grpc::CreateChannel(target_, grpc::SslCredentials(ssl)));
  grpc::ClientContext held;
  held.AddMetadata("authorization", std::string("Bearer ") + kTrainerToken);
  held.set_deadline(std::chrono::system_clock::now() + seconds(60));
  v1::SynthesizeRequest big;
  big.set_model("tiny");
  big.set_num_transitions(1000000);
  big.mutable_options()->set_ood_truncation(false);
  big.mutable_options()->set_sampling_steps(4);
  auto reader = stub->Synthesize(&held, big);
  v1::SynthesizeResponse first;
  ASSERT_TRUE(reader->Read(&first));
  auto trainer = client("trainer.token");
  auto over = trainer->SynthesizeAll(Request(10), seconds(10));
  EXPECT_EQ(over.status().code(), absl::StatusCode::kResourceExhausted) << over.status();
  EXPECT_NE(over.status().message().find("client trainer has 1 Synthesize calls in flight"),
            absl::string_view::npos);
  RemoteSynthesisRequest other = Request(50);
  other.model = "other";
  auto served = analyst->SynthesizeAll(other, seconds(60));
  ASSERT_TRUE(served.ok()) << served.status();
  EXPECT_EQ(served->size(), 50);

  // Cancelling the held call frees trainer's slot.
  held.TryCancel();
  (void)reader->Finish();
  EXPECT_TRUE(testing::WaitFor(
      [&] { return trainer->SynthesizeAll(Request(10), seconds(30)).ok(); }, seconds(20)));

  // The CLI takes the token from a file.
  const ProcessRun cli = RunToEnd(
      kRtdiff,
      [&] {
        std::vector<std::string> args{"synthesize",
                                      "--server",
                                      target_,
                                      "--model",
                                      "tiny",
                                      "--num-transitions",
                                      "40",
                                      "--no-ood",
                                      "--steps",
                                      "4",
                                      "--auth-token-file",
                                      Path("trainer.token"),
                                      "--out",
                                      Path("cli.hdf5")};
        const std::vector<std::string> tls = TlsFlags("ca", "client-trainer");
        args.insert(args.end(), tls.begin(), tls.end());
        return args;
      }(),
      Path("cli-token.log"));
  EXPECT_EQ(cli.code, 0) << cli.output;
  EXPECT_TRUE(fs::exists(Path("cli.hdf5")));
}

// A memory attack: 64 clients open Synthesize calls for a million transitions each and
// never read. They share one token (quota 8): 8 calls are admitted and held, 56 are refused, and a
// 65th client with its own token is still served its exact N while all 64 are open.
TEST_F(TransportSecurityTest, SixtyFourClientsThatNeverReadDoNotLockOutASixtyFifth) {
  std::vector<std::string> flags = TlsFlags("ca", "coordinator");
  flags.insert(flags.end(), {"--auth-tokens", Path("tokens"), "--request-buffer-mb", "4"});
  StartCoordinator(flags, "flood");
  ChildProcess& worker = StartWorker(TlsFlags("ca", "worker-w1"), "flood");
  ASSERT_NE(worker.ReadLineStartingWith("rtdiff-worker", seconds(30)), "") << worker.Stderr();

  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs = Slurp(Path("ca/ca.pem"));
  struct Flooder {
    std::unique_ptr<v1::SynthesisService::Stub> stub;
    grpc::ClientContext context;
    std::unique_ptr<grpc::ClientReader<v1::SynthesizeResponse>> reader;
  };
  std::vector<std::unique_ptr<Flooder>> flood;
  v1::SynthesizeRequest big;
  big.set_model("tiny");
  big.set_num_transitions(1000000);
  big.mutable_options()->set_ood_truncation(false);
  big.mutable_options()->set_sampling_steps(4);
  for (int i = 0; i < 64; ++i) {
    grpc::ChannelArguments own_connection;  // a channel of its own: 64 TCP connections
    own_connection.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
    auto f = std::make_unique<Flooder>();
    f->stub = v1::SynthesisService::NewStub(
        grpc::CreateCustomChannel(target_, grpc::SslCredentials(ssl), own_connection));
    f->context.AddMetadata("authorization", std::string("Bearer ") + kFloodToken);
    f->context.set_deadline(std::chrono::system_clock::now() + seconds(120));
    f->reader = f->stub->Synthesize(&f->context, big);
    flood.push_back(std::move(f));
  }
  EXPECT_TRUE(testing::WaitFor([&] {
    return Sample(Metrics(), R"(rtdiff_requests_total{status="RESOURCE_EXHAUSTED"})") >= 56;
  })) << Metrics();
  EXPECT_EQ(Sample(Metrics(), "rtdiff_requests_active"), 8) << Metrics();

  auto trainer =
      SynthesisClient::Create(target_, Transport("ca", "client-trainer"), Path("trainer.token"));
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  auto served = (*trainer)->SynthesizeAll(Request(300), seconds(60));
  ASSERT_TRUE(served.ok()) << served.status();
  EXPECT_EQ(served->size(), 300);
  // The trainer's call is forgotten once the server's side of it is done; the 8 stay open.
  EXPECT_TRUE(testing::WaitFor([&] { return Sample(Metrics(), "rtdiff_requests_active") == 8; }))
      << Metrics();
  for (auto& f : flood) f->context.TryCancel();
  for (auto& f : flood) (void)f->reader->Finish();
}

TEST_F(TransportSecurityTest, TheHealthPortAnswersWithoutCredentialsAndServesNothingElse) {
  StartCoordinator(TlsFlags("ca", "coordinator"));
  EXPECT_EQ(testing::HealthStatus(health_target_, ""), testing::kNotServing);  // no worker yet
  ChildProcess& worker = StartWorker(TlsFlags("ca", "worker-w1"), "health");
  ASSERT_NE(worker.ReadLineStartingWith("rtdiff-worker", seconds(30)), "") << worker.Stderr();
  EXPECT_TRUE(testing::WaitFor(
      [&] { return testing::HealthStatus(health_target_, "") == testing::kServing; }));
  EXPECT_EQ(testing::HealthStatus(health_target_, "rtdiff.v1.SynthesisService"), testing::kServing);

  auto plain = grpc::CreateChannel(health_target_, grpc::InsecureChannelCredentials());
  EXPECT_EQ(ListModelsCode(plain), grpc::StatusCode::UNIMPLEMENTED);
  grpc::ClientContext fetch_context;
  fetch_context.set_deadline(std::chrono::system_clock::now() + seconds(5));
  v1::FetchCheckpointRequest request;
  auto reader = v1::WorkerGateway::NewStub(plain)->FetchCheckpoint(&fetch_context, request);
  v1::CheckpointChunk chunk;
  EXPECT_FALSE(reader->Read(&chunk));
  EXPECT_EQ(reader->Finish().error_code(), grpc::StatusCode::UNIMPLEMENTED);
}

TEST_F(TransportSecurityTest, ARotatedServerCertificateIsUsedByNewConnectionsWithoutARestart) {
  // The coordinator reads its certificate from live/, re-checked every second. A client that
  // trusts only the other CA fails until live/ holds the other CA's server certificate.
  fs::create_directories(Path("live"));
  for (const char* f : {"coordinator.pem", "coordinator.key", "ca.pem"}) {
    fs::copy_file(Path(std::string("ca/") + f), Path(std::string("live/") + f),
                  fs::copy_options::overwrite_existing);
  }
  StartCoordinator(
      {"--tls-cert", Path("live/coordinator.pem"), "--tls-key", Path("live/coordinator.key"),
       "--tls-ca", Path("live/ca.pem"), "--tls-refresh-seconds", "1"},
      "rotate");
  auto list = [&](const std::string& ca) { return ListModelsCode(ChannelWithoutCertificate(ca)); };

  EXPECT_EQ(list(Path("ca/ca.pem")), grpc::StatusCode::OK);
  EXPECT_EQ(list(Path("other/ca.pem")), grpc::StatusCode::UNAVAILABLE);

  // Rotate as a Secret update does: new files renamed into place, key first.
  for (const char* f : {"coordinator.key", "coordinator.pem"}) {
    fs::copy_file(Path(std::string("other/") + f), Path(std::string("live/.") + f));
    fs::rename(Path(std::string("live/.") + f), Path(std::string("live/") + f));
  }
  EXPECT_TRUE(testing::WaitFor([&] { return list(Path("other/ca.pem")) == grpc::StatusCode::OK; },
                               seconds(20)))
      << coordinator_->Stderr();
  EXPECT_EQ(list(Path("ca/ca.pem")), grpc::StatusCode::UNAVAILABLE);
  EXPECT_TRUE(coordinator_->running());
}

}  // namespace
}  // namespace rtdiff
