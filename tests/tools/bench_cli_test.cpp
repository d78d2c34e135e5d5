// exo bench: kernels timed in turns with LBS carry their ratio to it (DQS, the compressed cage tables).
#include <gtest/gtest.h>

#include <cmath>
#include <string>

#include <nlohmann/json.hpp>

#include "test_util.h"

namespace exo::test {
namespace {

// The records of `exo bench <args> --json`.
nlohmann::json BenchRecords(const std::string& args) {
  const auto r = Exo("bench " + args + " --json");
  EXPECT_EQ(r.exit_code, 0) << r.output;
  if (r.exit_code != 0) return nlohmann::json::array();
  return nlohmann::json::parse(r.output.substr(r.output.find('{')))["results"];
}

// A record's ratio_to_lbs and its spread: finite, positive, min ≤ median ≤ max.
void ExpectRatioSpread(const nlohmann::json& rec) {
  ASSERT_TRUE(rec.contains("ratio_to_lbs")) << rec.dump();
  const double median = rec["ratio_to_lbs"], lo = rec["ratio_to_lbs_min"], hi = rec["ratio_to_lbs_max"],
               best = rec["ratio_to_lbs_best"];
  EXPECT_TRUE(std::isfinite(lo) && std::isfinite(hi) && std::isfinite(best)) << rec.dump();
  EXPECT_GT(lo, 0.0) << rec.dump();
  EXPECT_GT(best, 0.0) << rec.dump();
  EXPECT_LE(lo, median) << rec.dump();
  EXPECT_LE(median, hi) << rec.dump();
}

TEST(BenchCli, DqsRecordsCarryTheirRatioToLbsOfTheSameRounds) {
  int dqs = 0, lbs = 0;
  for (const auto& rec : BenchRecords("--filter skinning --threads 1 --repeats 3 --vertices 4096")) {
    const std::string kernel = rec["kernel"];
    if (kernel == "lbs") ++lbs;
    if (kernel != "dqs") continue;
    ++dqs;
    ExpectRatioSpread(rec);
  }
  EXPECT_EQ(lbs, 2);  // positions only and with normals
  EXPECT_EQ(dqs, 2);
  // DQS alone: no LBS to compare with, so no ratio.
  const auto only = BenchRecords("--filter skinning-dqs --threads 1 --repeats 1 --vertices 1024");
  ASSERT_EQ(only.size(), 2u) << only.dump();
  for (const auto& rec : only) {
    EXPECT_EQ(rec["kernel"], "dqs");
    EXPECT_FALSE(rec.contains("ratio_to_lbs")) << rec.dump();
  }
}

// The compressed cage tables run as many points as LBS does and are timed in turns with LBS-4:
// their records carry the ratio of the same rounds; the exact layouts (fewer points) do not.
TEST(BenchCli, CompressedCageRecordsCarryTheirRatioToLbsOfTheSameRounds) {
  int compressed = 0, exact = 0;
  for (const auto& rec : BenchRecords("--filter cage --threads 1 --repeats 3 --vertices 8192")) {
    if (rec["kernel"] != "cage") continue;
    const std::string layout = rec["layout"];
    if (layout.rfind("compressed", 0) != 0) {
      ++exact;
      EXPECT_FALSE(rec.contains("ratio_to_lbs")) << rec.dump();
      continue;
    }
    ++compressed;
    ExpectRatioSpread(rec);
    EXPECT_EQ(rec["vertices"], 8192) << rec.dump();
  }
  EXPECT_EQ(compressed, 8);  // float and int16 encodings of the three prisms and the arm
  EXPECT_GT(exact, 0);
}

}  // namespace
}  // namespace exo::test
