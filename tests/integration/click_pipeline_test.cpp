// pretrain-ast -> finetune-ast -> features end to end on episodes collected in the simulated cell
// (small images, few steps): every artefact opens and has the right shapes; bad inputs fail clearly.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "ipress/ast/click_detector.h"
#include "ipress/data/dataset.h"
#include "ipress/data/feature_cache.h"
#include "support/run_command.h"

namespace fs = std::filesystem;
using ipress::testing::ipress_binary;
using ipress::testing::run_command;

TEST(ClickPipeline, CollectPretrainFinetuneFeatures) {
  const fs::path dir = fs::temp_directory_path() / ("ipress_click_it_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  auto f = [&](const std::string& n) { return (dir / n).string(); };
  const std::string bin = ipress_binary();

  auto r = run_command(bin + " collect --image-size 24x32 --episodes 3 --threads 2 --valid-fraction 0.34 --seed 5 --out " + f("demos.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;

  r = run_command(bin + " pretrain-ast --preset ast-tiny --steps 2 --batch 2 --valid-per-class 1 --threads 2 --out " + f("gen.safetensors"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  {
    ipress::ast::AstCheckpoint g = ipress::ast::load_ast_checkpoint(f("gen.safetensors"));
    EXPECT_EQ(g.task, "generic");
    EXPECT_EQ(g.model->config().num_classes, static_cast<int64_t>(g.classes.size()));
    std::ifstream rf(f("gen.json"));
    const nlohmann::json j = nlohmann::json::parse(rf);
    EXPECT_EQ(j["heldout_per_class"].size(), g.classes.size());
  }

  r = run_command(bin + " finetune-ast --data " + f("demos.h5") + " --init " + f("gen.safetensors") + " --out " +
                  f("click.safetensors") + " --epochs 1 --max-steps-per-epoch 2 --batch 2 --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("valid"), std::string::npos) << r.output;
  {
    ipress::ast::AstCheckpoint c = ipress::ast::load_ast_checkpoint(f("click.safetensors"));
    EXPECT_EQ(c.task, "click");
    EXPECT_EQ(c.model->config().num_classes, 1);
    std::ifstream rf(f("click.json"));
    const nlohmann::json j = nlohmann::json::parse(rf);
    for (const char* k : {"train", "valid"})
      for (const char* m : {"precision", "recall", "f1", "fn_rate", "fp_rate", "roc_auc", "threshold", "confusion"})
        EXPECT_TRUE(j[k].contains(m)) << k << "." << m;
    EXPECT_TRUE(j.contains("linear_probe_generic"));
    EXPECT_TRUE(j["latency"]["valid"].contains("mean_steps"));
  }

  r = run_command(bin + " features --data " + f("demos.h5") + " --ast " + f("click.safetensors") + " --out " + f("feats.h5") + " --threads 2");
  ASSERT_EQ(r.exit_code, 0) << r.output;
  {
    ipress::data::FeatureCache fc(f("feats.h5"));
    ipress::data::DatasetReader reader(f("demos.h5"));
    ASSERT_EQ(fc.episodes(), reader.episodes());
    for (const std::string& ep : reader.episodes()) {
      const int64_t T = reader.meta(ep).num_samples;
      EXPECT_EQ(fc.embedding(ep).size(), size_t(T * 192));
      EXPECT_EQ(fc.logits(ep).size(), size_t(T));
      EXPECT_EQ(fc.predicted_state(ep).size(), size_t(T));
    }
  }
  r = run_command(bin + " features --data " + f("demos.h5") + " --ast " + f("click.safetensors") + " --out " + f("feats.h5"));
  ASSERT_EQ(r.exit_code, 0) << r.output;
  EXPECT_NE(r.output.find("reused"), std::string::npos) << r.output;

  // Bad inputs: a checkpoint of another model (the dataset is not a checkpoint), missing file.
  r = run_command(bin + " finetune-ast --data " + f("demos.h5") + " --init " + f("demos.h5") + " --out " + f("x.safetensors"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("ipress: error:"), std::string::npos) << r.output;
  EXPECT_FALSE(fs::exists(f("x.safetensors")));
  r = run_command(bin + " features --data " + f("nope.h5") + " --ast " + f("click.safetensors") + " --out " + f("y.h5"));
  EXPECT_NE(r.exit_code, 0);
  EXPECT_NE(r.output.find("nope.h5"), std::string::npos) << r.output;
  fs::remove_all(dir);
}
