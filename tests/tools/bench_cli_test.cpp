// exo bench: kernels timed in turns with LBS carry their ratio to it (DQS, the compressed cage tables).
#include <gtest/gtest.h>

#include <cmath>

#include <nlohmann/json.hpp>

#include "test_util.h"

namespace exo::test {
namespace {

TEST(BenchCli, DqsRecordsCarryTheirRatioToLbsOfTheSameRounds) {
  const auto r = Exo("bench --filter skinning --threads 1 --repeats 3 --vertices 4096 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto results = nlohmann::json::parse(r.output.substr(r.output.find('{')))["results"];
  int dqs = 0, lbs = 0;
  for (const auto& rec : results) {
    const std::string kernel = rec["kernel"];
    if (kernel == "lbs") ++lbs;
    if (kernel != "dqs") continue;
    ++dqs;
    const double median = rec["ratio_to_lbs"], lo = rec["ratio_to_lbs_min"], hi = rec["ratio_to_lbs_max"],
                 best = rec["ratio_to_lbs_best"];
    EXPECT_TRUE(std::isfinite(lo) && std::isfinite(hi) && std::isfinite(best)) << rec.dump();
    EXPECT_GT(lo, 0.0) << rec.dump();
    EXPECT_GT(best, 0.0) << rec.dump();
    EXPECT_LE(lo, median) << rec.dump();
    EXPECT_LE(median, hi) << rec.dump();
  }
  EXPECT_EQ(lbs, 2);  // positions only and with normals
  EXPECT_EQ(dqs, 2);
  // DQS alone: no LBS to compare with, so no ratio.
  const auto alone = Exo("bench --filter skinning-dqs --threads 1 --repeats 1 --vertices 1024 --json");
  ASSERT_EQ(alone.exit_code, 0) << alone.output;
  const auto only = nlohmann::json::parse(alone.output.substr(alone.output.find('{')))["results"];
  ASSERT_EQ(only.size(), 2u) << only.dump();
  for (const auto& rec : only) {
    EXPECT_EQ(rec["kernel"], "dqs");
    EXPECT_FALSE(rec.contains("ratio_to_lbs")) << rec.dump();
  }
}

// The compressed cage tables run as many points as LBS does and are timed in turns with LBS-4:
// their records carry the ratio of the same rounds; the exact layouts (fewer points) do not.
TEST(BenchCli, CompressedCageRecordsCarryTheirRatioToLbsOfTheSameRounds) {
  const auto r = Exo("bench --filter cage --threads 1 --repeats 3 --vertices 8192 --json");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  const auto results = nlohmann::json::parse(r.output.substr(r.output.find('{')))["results"];
  int compressed = 0, exact = 0;
  for (const auto& rec : results) {
    if (rec["kernel"] != "cage") continue;
    const std::string layout = rec["layout"];
    if (layout.rfind("compressed", 0) != 0) {
      ++exact;
      EXPECT_FALSE(rec.contains("ratio_to_lbs")) << rec.dump();
      continue;
    }
    ++compressed;
    ASSERT_TRUE(rec.contains("ratio_to_lbs")) << rec.dump();
    const double median = rec["ratio_to_lbs"], lo = rec["ratio_to_lbs_min"], hi = rec["ratio_to_lbs_max"],
                 best = rec["ratio_to_lbs_best"];
    EXPECT_GT(lo, 0.0) << rec.dump();
    EXPECT_GT(best, 0.0) << rec.dump();
    EXPECT_LE(lo, median) << rec.dump();
    EXPECT_LE(median, hi) << rec.dump();
    EXPECT_EQ(rec["vertices"], 8192) << rec.dump();
  }
  EXPECT_EQ(compressed, 8);  // float and int16 encodings of the three prisms and the arm
  EXPECT_GT(exact, 0);
}

}  // namespace
}  // namespace exo::test
