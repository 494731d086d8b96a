// conv2d forward and backward on every ResNet-18 stage shape (batch 8, 3x216x288 input), next to
// Eigen's own GEMM rate (2048^3, same run) and the naive twin on a small shape.
// FLOP: forward 2*N*Cout*OH*OW*Cin*KH*KW; backward twice that (dx and dweight), once for the stem
// (whose input needs no gradient, as in training). Args: stage index, threads, algorithm (0: the
// default, Winograd F(2x2, 3x3) on the stride-1 3x3 shapes; 1: the GEMM products, the reference in
// the same run). The FLOP are the direct convolution's for both, so GFLOP/s compare times.
#include "bench_util.h"
#include "ipress/kernels/conv.h"
#include "ipress/kernels/naive.h"

namespace {
using ipress::bench::random_vec;
using ipress::bench::report_gflops;
using ipress::kernels::Conv2dShape;

struct Stage {
  const char* name;
  Conv2dShape s;
};

Conv2dShape make(int64_t c_in, int64_t h, int64_t w, int64_t c_out, int64_t k, int64_t stride,
                 int64_t pad, int64_t n = 8) {
  Conv2dShape s{n, c_in, h, w, c_out, k, k};
  s.stride_h = s.stride_w = stride;
  s.pad_h = s.pad_w = pad;
  return s;
}

const Stage kStages[] = {
    {"conv1_7x7s2_3-64_216x288", make(3, 216, 288, 64, 7, 2, 3)},
    {"layer1_3x3_64-64_54x72", make(64, 54, 72, 64, 3, 1, 1)},
    {"layer2_3x3s2_64-128_54x72", make(64, 54, 72, 128, 3, 2, 1)},
    {"layer2_3x3_128-128_27x36", make(128, 27, 36, 128, 3, 1, 1)},
    {"layer2_1x1s2_64-128_54x72", make(64, 54, 72, 128, 1, 2, 0)},
    {"layer3_3x3s2_128-256_27x36", make(128, 27, 36, 256, 3, 2, 1)},
    {"layer3_3x3_256-256_14x18", make(256, 14, 18, 256, 3, 1, 1)},
    {"layer3_1x1s2_128-256_27x36", make(128, 27, 36, 256, 1, 2, 0)},
    {"layer4_3x3s2_256-512_14x18", make(256, 14, 18, 512, 3, 2, 1)},
    {"layer4_3x3_512-512_7x9", make(512, 7, 9, 512, 3, 1, 1)},
    {"layer4_1x1s2_256-512_14x18", make(256, 14, 18, 512, 1, 2, 0)},
    // the quick preset's small keypoint encoder, its stride-1 conv3: a training batch (32 samples
    // x 2 frames) and one frame in evaluate's act
    {"small_conv3_3x3_64-64_16x22_b64", make(64, 16, 22, 64, 3, 1, 1, 64)},
    {"small_conv3_3x3_64-64_16x22_b1", make(64, 16, 22, 64, 3, 1, 1, 1)},
    // the Diffusion Policy train step's ResNet-18 (bm_diffusion, quick: 128 frames of 108 x 144),
    // its stride-1 3x3 stages
    {"dp_layer1_3x3_64-64_27x36_b128", make(64, 27, 36, 64, 3, 1, 1, 128)},
    {"dp_layer2_3x3_128-128_14x18_b128", make(128, 14, 18, 128, 3, 1, 1, 128)},
    {"dp_layer3_3x3_256-256_7x9_b128", make(256, 7, 9, 256, 3, 1, 1, 128)},
    {"dp_layer4_3x3_512-512_4x5_b128", make(512, 4, 5, 512, 3, 1, 1, 128)},
};
constexpr int kNumStages = sizeof(kStages) / sizeof(kStages[0]);

double fwd_flops(const Conv2dShape& s) {
  return 2.0 * s.n * s.c_out * s.out_h() * s.out_w() * s.c_in * s.kh * s.kw;
}

struct Buffers {
  std::vector<float> x, w, b, y, dx, dw, db;
  explicit Buffers(const Conv2dShape& s)
      : x(random_vec(s.n * s.c_in * s.h * s.w, 1)),
        w(random_vec(s.c_out * s.c_in * s.kh * s.kw, 2)),
        b(random_vec(s.c_out, 3)),
        y(random_vec(s.n * s.c_out * s.out_h() * s.out_w(), 4)),
        dx(x.size()),
        dw(w.size()),
        db(b.size()) {}
};

using ipress::kernels::ConvAlgorithm;
// 0: the default (F(4x4) Winograd, F(2x2) where 4 x 4 tiles do not fit), 1: the GEMM products, 2: F(2x2)
ConvAlgorithm algorithm_arg(int64_t a) {
  return a == 0 ? ConvAlgorithm::kWinograd4x4 : a == 1 ? ConvAlgorithm::kGemm : ConvAlgorithm::kWinograd2x2;
}

std::string tile_label(int tile) { return tile == 0 ? "gemm" : tile == 4 ? "winograd 4x4" : "winograd 2x2"; }

void BM_conv2d_fwd(benchmark::State& state) {
  const auto& st = kStages[state.range(0)];
  ipress::set_num_threads(static_cast<int>(state.range(1)));
  const ipress::kernels::ConvAlgorithmScope algorithm(algorithm_arg(state.range(2)));
  Buffers B(st.s);
  for (auto _ : state) {
    ipress::kernels::conv2d_forward(st.s, B.x.data(), B.w.data(), B.b.data(), B.y.data());
    benchmark::ClobberMemory();
  }
  report_gflops(state, fwd_flops(st.s));
  state.SetLabel(std::string(st.name) + " " + tile_label(ipress::kernels::conv2d_winograd_tile(st.s)));
}

void BM_conv2d_bwd(benchmark::State& state) {
  const auto& st = kStages[state.range(0)];
  ipress::set_num_threads(static_cast<int>(state.range(1)));
  const ipress::kernels::ConvAlgorithmScope algorithm(algorithm_arg(state.range(2)));
  Buffers B(st.s);
  const bool stem = state.range(0) == 0;
  for (auto _ : state) {
    ipress::kernels::conv2d_backward(st.s, B.x.data(), B.w.data(), B.y.data(),
                                     stem ? nullptr : B.dx.data(), B.dw.data(), B.db.data());
    benchmark::ClobberMemory();
  }
  report_gflops(state, (stem ? 1.0 : 2.0) * fwd_flops(st.s));
  state.SetLabel(std::string(st.name) + " dw " + tile_label(ipress::kernels::conv2d_weight_grad_winograd_tile(st.s)) +
                 ", dx " + tile_label(ipress::kernels::conv2d_data_grad_winograd_tile(st.s)));
}

// Whole ResNet-18 conv work of one training step (forward + backward of every conv, with each
// stage shape counted as many times as it occurs: layer1 4 convs, layer2-4 3 + downsample).
void BM_resnet18_convs_fwd_bwd(benchmark::State& state) {
  ipress::set_num_threads(static_cast<int>(state.range(0)));
  const ipress::kernels::ConvAlgorithmScope algorithm(algorithm_arg(state.range(1)));
  const int count[kNumStages] = {1, 4, 1, 3, 1, 1, 3, 1, 1, 3, 1, 0, 0, 0, 0, 0, 0};
  std::vector<Buffers> bufs;
  for (const auto& st : kStages) bufs.emplace_back(st.s);
  double flops = 0;
  for (int i = 0; i < kNumStages; ++i)
    flops += count[i] * (i == 0 ? 2.0 : 3.0) * fwd_flops(kStages[i].s);
  for (auto _ : state) {
    for (int i = 0; i < kNumStages; ++i)
      for (int r = 0; r < count[i]; ++r) {
        auto& B = bufs[i];
        const auto& s = kStages[i].s;
        ipress::kernels::conv2d_forward(s, B.x.data(), B.w.data(), nullptr, B.y.data());
        ipress::kernels::conv2d_backward(s, B.x.data(), B.w.data(), B.y.data(),
                                         i == 0 ? nullptr : B.dx.data(), B.dw.data(), nullptr);
      }
    benchmark::ClobberMemory();
  }
  report_gflops(state, flops);
  state.SetLabel(ipress::kernels::to_string(algorithm_arg(state.range(1))));
}

void BM_conv2d_small(benchmark::State& state) {
  const bool naive = state.range(0) != 0;
  ipress::set_num_threads(1);
  const Conv2dShape s = make(16, 18, 24, 16, 3, 1, 1, 2);
  Buffers B(s);
  for (auto _ : state) {
    if (naive) ipress::kernels::conv2d_forward_naive(s, B.x.data(), B.w.data(), B.b.data(), B.y.data());
    else ipress::kernels::conv2d_forward(s, B.x.data(), B.w.data(), B.b.data(), B.y.data());
    benchmark::ClobberMemory();
  }
  report_gflops(state, fwd_flops(s));
  state.SetLabel(naive ? "naive, 1 thread" : "fast, 1 thread");
}

void stages(benchmark::internal::Benchmark* b) {
  for (int t : {2, 1})
    for (int i = 0; i < kNumStages; ++i)
      for (int a : {0, 1, 2}) {  // the products and F(2x2) beside the shapes that take Winograd
        const bool winograd = ipress::kernels::conv2d_uses_winograd(kStages[i].s);
        const ipress::kernels::ConvAlgorithmScope algorithm(algorithm_arg(a));
        if (a == 0 || (winograd && (a == 1 || ipress::kernels::conv2d_uses_winograd(kStages[i].s))))
          b->Args({i, t, a});
      }
}

BENCHMARK(ipress::bench::BM_eigen_gemm)->Args({2048, 2048, 2048, 2})->Args({2048, 2048, 2048, 1})
    ->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_conv2d_fwd)->Apply(stages)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_conv2d_bwd)->Apply(stages)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_resnet18_convs_fwd_bwd)->Args({2, 0})->Args({2, 1})->Args({2, 2})->Args({1, 0})->Args({1, 1})->Args({1, 2})->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_conv2d_small)->Arg(1)->Arg(0)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
