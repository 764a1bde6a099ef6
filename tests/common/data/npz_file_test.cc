#include "common/data/npz_file.h"

#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

#include "common/data/dataset.h"

namespace rtdiff {
namespace {

namespace fs = std::filesystem;

Dataset MakeDataset(int64_t n) {
  Dataset d;
  d.observations = FloatMatrix(n, 4);
  d.actions = FloatMatrix(n, 2);
  d.next_observations = FloatMatrix(n, 4);
  for (int64_t t = 0; t < n; ++t) {
    for (int64_t c = 0; c < 4; ++c) {
      d.observations.at(t, c) = 0.1f * static_cast<float>(t) + static_cast<float>(c) / 3.0f;
      d.next_observations.at(t, c) = d.observations.at(t, c) + 1e-3f;
    }
    d.actions.at(t, 0) = -0.7f;
    d.actions.at(t, 1) = 1.0f / static_cast<float>(t + 1);
    d.rewards.push_back(t % 5 == 0 ? 1.0f : 0.0f);
    d.terminals.push_back(t % 7 == 6 ? 1 : 0);
    d.timeouts.push_back(t % 10 == 9 ? 1 : 0);
  }
  return d;
}

std::string Slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
}

void Spit(const std::string& path, const std::string& bytes) {
  std::ofstream(path, std::ios::binary | std::ios::trunc) << bytes;
}

struct PythonRun {
  int code = -1;
  std::string output;
};

PythonRun Python(const std::string& script) {
  const std::string command = "/usr/bin/python3 -c \"" + script + "\" 2>&1";
  PythonRun r;
  FILE* pipe = ::popen(command.c_str(), "r");
  char buf[4096];
  for (size_t n; (n = std::fread(buf, 1, sizeof(buf), pipe)) > 0;) r.output.append(buf, n);
  const int status = ::pclose(pipe);
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  return r;
}

class NpzFileTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::path(::testing::TempDir()) /
           ("npz_file_test." +
            std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()) + "." +
            std::to_string(::getpid()));
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

::testing::AssertionResult Fails(const absl::StatusOr<Dataset>& r, absl::StatusCode code,
                                 const std::string& part) {
  if (r.ok()) return ::testing::AssertionFailure() << "read succeeded";
  if (r.status().code() != code || r.status().message().find(part) == std::string::npos) {
    return ::testing::AssertionFailure() << r.status() << " (wanted '" << part << "')";
  }
  return ::testing::AssertionSuccess();
}

TEST_F(NpzFileTest, WriteThenReadIsExact) {
  const Dataset d = MakeDataset(50);
  ASSERT_TRUE(WriteNpzDataset(Path("a.npz"), d).ok());
  auto back = ReadNpzDataset(Path("a.npz"));
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->observations.data, d.observations.data);
  EXPECT_EQ(back->actions.data, d.actions.data);
  EXPECT_EQ(back->next_observations.data, d.next_observations.data);
  EXPECT_EQ(back->rewards, d.rewards);
  EXPECT_EQ(back->terminals, d.terminals);
  EXPECT_EQ(back->timeouts, d.timeouts);
  EXPECT_FALSE(fs::exists(Path("a.npz.tmp." + std::to_string(::getpid()))));
  EXPECT_TRUE(IsNpzPath("x/AUG.NPZ"));
  EXPECT_FALSE(IsNpzPath("aug.hdf5"));
}

// numpy reads what rtdiff writes: SynthER's five keys as float32 (plus timeouts), exact values.
TEST_F(NpzFileTest, NumpyReadsTheFileAsSynthersLayout) {
  ASSERT_TRUE(WriteNpzDataset(Path("a.npz"), MakeDataset(20)).ok());
  const PythonRun r = Python(
      "import numpy as np\n"
      "z = np.load('" +
      Path("a.npz") +
      "')\n"
      "assert sorted(z.files) == sorted(['observations', 'actions', 'rewards', "
      "'next_observations', 'terminals', 'timeouts']), z.files\n"
      "assert all(z[k].dtype == np.float32 for k in z.files)\n"
      "assert z['observations'].shape == (20, 4) and z['rewards'].shape == (20,)\n"
      "assert z['terminals'][6] == 1.0 and z['terminals'][5] == 0.0\n"
      "assert z['actions'][3, 1] == np.float32(1.0) / np.float32(4)\n"
      "print('ok')");
  EXPECT_EQ(r.code, 0) << r.output;
  EXPECT_EQ(r.output, "ok\n");
}

// rtdiff reads what numpy writes: savez_compressed (deflate, zip64 local headers), float64 and
// bool arrays, rewards [N, 1], no timeouts.
TEST_F(NpzFileTest, ReadsNumpysCompressedFileWithOtherDtypes) {
  const PythonRun r = Python(
      "import numpy as np\n"
      "n = 30\n"
      "o = np.arange(n * 4, dtype=np.float64).reshape(n, 4) / 8\n"
      "np.savez_compressed('" +
      Path("np.npz") +
      "', observations=o, actions=np.ones((n, 2), "
      "np.float32), rewards=np.arange(n, dtype=np.float32)[:, None], next_observations=o + 1, "
      "terminals=(np.arange(n) % 3 == 0))\n");
  ASSERT_EQ(r.code, 0) << r.output;
  auto d = ReadNpzDataset(Path("np.npz"));
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->size(), 30);
  EXPECT_EQ(d->obs_dim(), 4);
  EXPECT_EQ(d->observations.at(29, 3), 119.0f / 8);
  EXPECT_EQ(d->next_observations.at(0, 0), 1.0f);
  EXPECT_EQ(d->rewards[7], 7.0f);
  EXPECT_EQ(d->terminals[3], 1);
  EXPECT_EQ(d->terminals[4], 0);
  EXPECT_EQ(d->timeouts, std::vector<uint8_t>(30, 0));
}

TEST_F(NpzFileTest, BadFilesAreRefusedNamingTheEntryAndWhatWasExpected) {
  EXPECT_TRUE(Fails(ReadNpzDataset(Path("none.npz")), absl::StatusCode::kNotFound, "none.npz"));
  Spit(Path("text.npz"), "hello, this is not a zip archive at all");
  EXPECT_TRUE(Fails(ReadNpzDataset(Path("text.npz")), absl::StatusCode::kInvalidArgument,
                    "not a zip archive"));

  const PythonRun r = Python(
      "import numpy as np\n"
      "n = 5\n"
      "f = np.zeros((n, 2), np.float32)\n"
      "np.savez('" +
      Path("nokey.npz") +
      "', observations=f, actions=f, rewards=f[:, 0], "
      "terminals=f[:, 0])\n"
      "np.savez('" +
      Path("shape.npz") +
      "', observations=f, actions=f, rewards=f, "
      "next_observations=f, terminals=f[:, 0])\n"
      "t = f[:, 0].copy(); t[2] = 2\n"
      "np.savez('" +
      Path("flag.npz") +
      "', observations=f, actions=f, rewards=f[:, 0], "
      "next_observations=f, terminals=t)\n"
      "np.savez('" +
      Path("rows.npz") +
      "', observations=f, actions=f[:4], rewards=f[:, 0], "
      "next_observations=f, terminals=f[:, 0])\n"
      "o = f.copy(); o[1, 1] = np.nan\n"
      "np.savez('" +
      Path("nan.npz") +
      "', observations=o, actions=f, rewards=f[:, 0], "
      "next_observations=f, terminals=f[:, 0])\n"
      "np.savez('" +
      Path("fortran.npz") +
      "', observations=np.asfortranarray(np.zeros((n, 3), "
      "np.float32)), actions=f, rewards=f[:, 0], next_observations=f, terminals=f[:, 0])\n"
      "np.savez('" +
      Path("str.npz") +
      "', observations=np.array([['a', 'b']] * n), actions=f, "
      "rewards=f[:, 0], next_observations=f, terminals=f[:, 0])\n");
  ASSERT_EQ(r.code, 0) << r.output;
  const auto invalid = absl::StatusCode::kInvalidArgument;
  EXPECT_TRUE(Fails(ReadNpzDataset(Path("nokey.npz")), invalid,
                    "key 'next_observations' is missing (no entry next_observations.npy); the "
                    "archive has: actions.npy, observations.npy, rewards.npy, terminals.npy"));
  EXPECT_TRUE(Fails(ReadNpzDataset(Path("shape.npz")), invalid,
                    "entry 'rewards.npy' has shape (5, 2), expected (N,) or (N, 1)"));
  EXPECT_TRUE(Fails(ReadNpzDataset(Path("flag.npz")), invalid,
                    "key 'terminals' holds 2 at row 2, expected 0 or 1"));
  EXPECT_TRUE(Fails(ReadNpzDataset(Path("rows.npz")), invalid,
                    "entry 'actions.npy' has 4 rows, expected 5"));
  EXPECT_TRUE(Fails(ReadNpzDataset(Path("nan.npz")), invalid, "observations"));
  EXPECT_TRUE(Fails(ReadNpzDataset(Path("fortran.npz")), invalid, "Fortran order"));
  EXPECT_TRUE(Fails(ReadNpzDataset(Path("str.npz")), invalid, "expected a float, integer or bool"));
}

TEST_F(NpzFileTest, CorruptTruncatedAndOversizedFilesFailCleanly) {
  ASSERT_TRUE(WriteNpzDataset(Path("a.npz"), MakeDataset(40)).ok());
  const std::string good = Slurp(Path("a.npz"));
  // A flipped byte inside the observations entry's data: its CRC no longer matches.
  std::string flipped = good;
  flipped[200] = static_cast<char>(flipped[200] ^ 0x40);
  EXPECT_TRUE(Fails(ParseNpzDataset(flipped, "flipped.npz"), absl::StatusCode::kInvalidArgument,
                    "entry 'observations.npy' fails its CRC-32 check"));
  // Every truncation point: an error, never a crash or a partial dataset.
  for (size_t cut = 0; cut < good.size(); cut += 97) {
    EXPECT_FALSE(ParseNpzDataset(good.substr(0, cut), "cut.npz").ok()) << cut;
  }
  // The entries decode to 40·(4+2+1+4+1+1)·4 bytes plus headers; a budget below that refuses.
  EXPECT_TRUE(Fails(ParseNpzDataset(good, "small.npz", 1000), absl::StatusCode::kResourceExhausted,
                    "past the read budget of 1000 bytes"));
  EXPECT_TRUE(ParseNpzDataset(good, "enough.npz", 1 << 20).ok());
}

TEST_F(NpzFileTest, WriteRefusesADatasetWithoutNextObservationsOrInvalid) {
  Dataset d = MakeDataset(5);
  d.next_observations = FloatMatrix();
  EXPECT_EQ(WriteNpzDataset(Path("b.npz"), d).code(), absl::StatusCode::kInvalidArgument);
  d = MakeDataset(5);
  d.rewards.pop_back();
  EXPECT_EQ(WriteNpzDataset(Path("b.npz"), d).code(), absl::StatusCode::kInvalidArgument);
  EXPECT_FALSE(fs::exists(Path("b.npz")));
  EXPECT_FALSE(WriteNpzDataset(Path("no/such/dir/b.npz"), MakeDataset(5)).ok());
}

}  // namespace
}  // namespace rtdiff
