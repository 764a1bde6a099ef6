#include "common/base/doc_fields.h"

#include <gtest/gtest.h>

#include <string>

namespace rtdiff {
namespace {

using json = nlohmann::json;

void ExpectError(const absl::Status& status, const std::string& part) {
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition) << status;
  EXPECT_NE(status.message().find(part), std::string::npos) << status << "\nwanted: " << part;
  EXPECT_EQ(status.message().rfind("f.bin: ", 0), 0u) << "the source comes first: " << status;
}

TEST(DocFieldsTest, ReadsTypedAndDottedFields) {
  const json doc = {{"format", "x"},   {"version", 2}, {"net", {{"width", 8}}},
                    {"v", {1.5, 2.0}}, {"flag", true}, {"loss", nullptr}};
  const DocFields r("f.bin", doc);
  EXPECT_EQ(*r.Int("net.width", 1, 10), 8);
  EXPECT_EQ(*r.Numbers<float>("v", 2), (std::vector<float>{1.5f, 2.0f}));
  EXPECT_TRUE(*r.Bool("flag"));
  EXPECT_TRUE(std::isnan(*r.Number("loss", /*null_is_nan=*/true)));
  EXPECT_TRUE(r.ExpectFormat("x", 2).ok());
  EXPECT_TRUE(r.Has("net.width"));
  EXPECT_FALSE(r.Has("net.depth"));
}

TEST(DocFieldsTest, EveryErrorNamesTheSourceAndTheField) {
  const json doc = {{"format", "x"},   {"version", 2}, {"net", {{"width", "8"}}},
                    {"v", {1.5, 2.0}}, {"n", 11},      {"loss", nullptr}};
  const DocFields r("f.bin", doc);
  ExpectError(r.Int("net.depth").status(), "field 'net.depth' is missing");
  ExpectError(r.Int("net.width").status(), "field 'net.width' must be an integer, got \"8\"");
  ExpectError(r.Int("n", 1, 10).status(), "field 'n' must be in [1, 10], got 11");
  ExpectError(r.Numbers<double>("v", 3).status(), "field 'v' has 2 values, expected 3");
  ExpectError(r.Number("loss").status(), "field 'loss' must be a number, got null");
  ExpectError(r.ExpectFormat("y", 2), "field 'format' is 'x', expected 'y'");
  ExpectError(r.ExpectFormat("x", 3), "field 'version' is 2, not supported");
  const json layer = {{"in", 0}};
  ExpectError(DocFields("f.bin", layer, "layers[2].").Int("in", 1, 4).status(),
              "field 'layers[2].in' must be in [1, 4], got 0");
}

// A mistyped value is described in the error without throwing: invalid UTF-8 in a string (which
// a plain json::dump() throws on; found by fuzz_ood_detector), and large arrays and maps
// described by size rather than dumped.
TEST(DocFieldsTest, AMistypedValueIsDescribedEvenWhenItIsNotValidUtf8) {
  const json doc = {{"bad", std::string("\xff\xfe not utf-8")},
                    {"big", json::array({1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15})},
                    {"map", {{"a", 1}, {"b", 2}}}};
  const DocFields r("f.bin", doc);
  ExpectError(r.Numbers<double>("bad").status(), "field 'bad' must be");
  ExpectError(r.Number("bad").status(), "field 'bad' must be a number, got \"");
  ExpectError(r.Int("big").status(), "field 'big' must be an integer, got an array of 15 elements");
  ExpectError(r.String("map").status(), "got a map of 2 entries");
}

TEST(DocFieldsTest, TruncatedCborAndBadJsonAreRefusedNamingTheSource) {
  const std::vector<uint8_t> cbor = json::to_cbor(json{{"format", "x"}, {"v", {1, 2, 3}}});
  const std::string truncated(cbor.begin(), cbor.end() - 2);
  ExpectError(ParseCbor(truncated, "f.bin").status(), "CBOR");
  ExpectError(ParseJson("{\"a\": ", "f.bin").status(), "not valid JSON");
  EXPECT_TRUE(ParseCbor(std::string(cbor.begin(), cbor.end()), "f.bin").ok());
}

TEST(DocFieldsTest, EveryKindOfValueRoundTripsThroughTheDepthLimitedReader) {
  json doc = {{"format", "rtdiff-test"},
              {"negative", -123456789012345},
              {"unsigned", 18446744073709551615ull},
              {"float", 0.1f},
              {"double", 1.0 / 3.0},
              {"null", nullptr},
              {"flag", true},
              {"bytes", json::binary({1, 2, 255})},
              {"nested", {{"list", {1, "two", {{"three", 3}}}}, {"empty", json::object()}}}};
  const std::vector<uint8_t> cbor = json::to_cbor(doc);
  absl::StatusOr<json> back = ParseCbor(std::string(cbor.begin(), cbor.end()), "f.bin");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(*back, json::from_cbor(cbor));
  absl::StatusOr<json> text = ParseJson(doc.dump(), "f.bin");
  ASSERT_TRUE(text.ok()) << text.status();
  EXPECT_EQ((*text)["nested"], doc["nested"]);
}

// A 100 KB file of nested arrays would overflow the stack of a recursive reader (a worker's job
// thread, which loads OOD detectors, has a small one): refused at kMaxDocumentDepth instead.
TEST(DocFieldsTest, DeeplyNestedDocumentsAreRefusedNotRecursedInto) {
  const std::string deep_cbor = std::string(100000, '\x81') + '\x00';  // [[[...[0]...]]]
  ExpectError(ParseCbor(deep_cbor, "f.bin").status(), "CBOR nested deeper than 64 levels");
  const std::string deep_json = std::string(100000, '[') + std::string(100000, ']');
  ExpectError(ParseJson(deep_json, "f.bin").status(), "JSON nested deeper than 64 levels");
  // Containers claiming more entries than memory holds: refused, not thrown (found by
  // tests/fuzz/fuzz_documents; the input is in its corpus).
  ExpectError(ParseCbor(std::string("\xbb\xff\xff\xff\xff\xff\xff\xff\xff", 9), "f.bin").status(),
              "CBOR");
  ExpectError(ParseCbor(std::string("\x9b\xff\xff\xff\xff\xff\xff\xff\xff", 9), "f.bin").status(),
              "CBOR");
  // The limit itself: 64 levels parse, 65 do not.
  EXPECT_TRUE(ParseCbor(std::string(kMaxDocumentDepth, '\x81') + '\x00', "f.bin").ok());
  ExpectError(ParseCbor(std::string(kMaxDocumentDepth + 1, '\x81') + '\x00', "f.bin").status(),
              "nested deeper");
}

}  // namespace
}  // namespace rtdiff
