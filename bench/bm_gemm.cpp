// GEMM: ipress::kernels::gemm next to a plain Eigen product (the reference "Eigen's own GEMM
// rate", same threads, same run) on 2048^3 and model shapes, linear forward+backward on AST
// token shapes, the few-columns path (batch-1 U-Net conv1d: weight (Cout, Cin*5) x im2col (Cin*5, T))
// beside Eigen on the same shapes, and the naive twin on a small shape. Args: M, N, K, threads.
// BM_gemm_ipress_t / BM_eigen_gemm_t: the model shapes with their transposes (args M, N, K,
// threads, op: 0 = A B, 1 = A B^T, 2 = A^T B): ipress's packed AVX-512 GEMM (gemm_avx512.h)
// beside Eigen's product written the same way, same threads, same run. BM_gemm_ipress_t_medium:
// the same at MatmulPrecision::kMedium (bfloat16 inputs, float32 sums: gemm_bf16.h).
#include "bench_util.h"
#include "ipress/base/threads.h"
#include "ipress/kernels/gemm.h"
#include "ipress/kernels/naive.h"

namespace {
using ipress::bench::random_vec;
using ipress::bench::report_gflops;
using ipress::bench::BM_eigen_gemm;

void BM_gemm_ipress(benchmark::State& state) {
  const int64_t M = state.range(0), N = state.range(1), K = state.range(2);
  ipress::set_num_threads(static_cast<int>(state.range(3)));
  const auto A = random_vec(M * K, 1), B = random_vec(K * N, 2);
  std::vector<float> C(M * N);
  for (auto _ : state) {
    ipress::kernels::gemm(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f, C.data(), N);
    benchmark::ClobberMemory();
  }
  report_gflops(state, 2.0 * M * N * K);
}

// The alternative threading: our own OpenMP split of C's columns into one block per thread,
// each a serial ipress gemm (vs Eigen's parallel GEMM, which shares packed panels).
void BM_gemm_split(benchmark::State& state) {
  const int64_t M = state.range(0), N = state.range(1), K = state.range(2);
  const int nt = static_cast<int>(state.range(3));
  const auto A = random_vec(M * K, 1), B = random_vec(K * N, 2);
  std::vector<float> C(M * N);
  for (auto _ : state) {
#pragma omp parallel num_threads(nt)
    {
      const int t = omp_get_thread_num(), T = omp_get_num_threads();
      const int64_t j0 = N * t / T, j1 = N * (t + 1) / T;
      ipress::kernels::gemm_serial(false, false, M, j1 - j0, K, 1.0f, A.data(), K, B.data() + j0,
                                   N, 0.0f, C.data() + j0, N);
    }
    benchmark::ClobberMemory();
  }
  report_gflops(state, 2.0 * M * N * K);
}

// op(A) op(B) for op code 0 = A B, 1 = A B^T, 2 = A^T B (operands stored as the op needs).
void gemm_t(benchmark::State& state, ipress::kernels::MatmulPrecision p) {
  const ipress::kernels::MatmulPrecisionScope precision(p);
  const int64_t M = state.range(0), N = state.range(1), K = state.range(2);
  ipress::set_num_threads(static_cast<int>(state.range(3)));
  const bool ta = state.range(4) == 2, tb = state.range(4) == 1;
  const auto A = random_vec(M * K, 1), B = random_vec(K * N, 2);
  std::vector<float> C(M * N);
  for (auto _ : state) {
    ipress::kernels::gemm(ta, tb, M, N, K, 1.0f, A.data(), ta ? M : K, B.data(), tb ? K : N,
                          0.0f, C.data(), N);
    benchmark::ClobberMemory();
  }
  report_gflops(state, 2.0 * M * N * K);
}

void BM_gemm_ipress_t(benchmark::State& state) {
  gemm_t(state, ipress::kernels::MatmulPrecision::kHighest);
}
void BM_gemm_ipress_t_medium(benchmark::State& state) {
  gemm_t(state, ipress::kernels::MatmulPrecision::kMedium);
}

void BM_eigen_gemm_t(benchmark::State& state) {
  using RowMat = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
  const int64_t M = state.range(0), N = state.range(1), K = state.range(2);
  omp_set_num_threads(static_cast<int>(state.range(3)));
  const int64_t op = state.range(4);
  RowMat A = op == 2 ? RowMat::Random(K, M) : RowMat::Random(M, K);
  RowMat B = op == 1 ? RowMat::Random(N, K) : RowMat::Random(K, N);
  RowMat C(M, N);
  for (auto _ : state) {
    if (op == 0) C.noalias() = A * B;
    else if (op == 1) C.noalias() = A * B.transpose();
    else C.noalias() = A.transpose() * B;
    benchmark::ClobberMemory();
  }
  report_gflops(state, 2.0 * M * N * K);
  omp_set_num_threads(omp_get_num_procs());
}

// AST-base at 350 tokens (linear y = x W^T: forward A B^T, dx = dy W: A B, dW = dy^T x: A^T B)
// and ResNet-18 at 216x288, batch 8, as conv.cpp's im2col gemms (forward W cols, dx W^T dy,
// dW dy cols^T).
void model_shapes(benchmark::internal::Benchmark* b) {
  for (int t : {1, 2}) {
    b->Args({350, 2304, 768, t, 1});   // AST qkv forward
    b->Args({350, 768, 768, t, 1});    // AST attention output projection forward
    b->Args({350, 3072, 768, t, 1});   // AST MLP up forward
    b->Args({350, 768, 3072, t, 1});   // AST MLP down forward
    b->Args({350, 768, 2304, t, 0});   // AST qkv backward dx
    b->Args({2304, 768, 350, t, 2});   // AST qkv backward dW
    b->Args({350, 768, 3072, t, 0});   // AST MLP up backward dx
    b->Args({3072, 768, 350, t, 2});   // AST MLP up backward dW
    b->Args({64, 3888, 576, t, 0});    // ResNet layer1 3x3 forward (one image, 54x72)
    b->Args({576, 3888, 64, t, 2});    // layer1 backward dx (col gradient)
    b->Args({64, 576, 3888, t, 1});    // layer1 backward dW
    b->Args({256, 504, 2304, t, 0});   // layer3 3x3 forward, 2 images of 14x18
    b->Args({2304, 504, 256, t, 2});   // layer3 backward dx
    b->Args({256, 2304, 504, t, 1});   // layer3 backward dW
    b->Args({512, 504, 4608, t, 0});   // layer4 3x3 forward, 8 images of 7x9
    b->Args({3088, 576, 192, t, 1});   // ast-tiny (the quick click detector, 8 x 386 tokens) qkv forward
    b->Args({3088, 768, 192, t, 1});   // ast-tiny MLP up forward
    b->Args({3088, 192, 768, t, 0});   // ast-tiny MLP up backward dx
    b->Args({768, 192, 3088, t, 2});   // ast-tiny MLP up backward dW
  }
}

void BM_gemm_naive(benchmark::State& state) {
  const int64_t M = state.range(0), N = state.range(1), K = state.range(2);
  const auto A = random_vec(M * K, 1), B = random_vec(K * N, 2);
  std::vector<float> C(M * N);
  for (auto _ : state) {
    ipress::kernels::gemm_naive(false, false, M, N, K, 1.0f, A.data(), K, B.data(), N, 0.0f,
                                C.data(), N);
    benchmark::ClobberMemory();
  }
  report_gflops(state, 2.0 * M * N * K);
}

// Linear layer y = x W^T + (bias elsewhere) with x (R, in), W (out, in): forward, then
// backward dx = dy W and dW = dy^T x; 6 R in out FLOP per iteration. Args: R, in, out, threads.
void BM_linear_fwd_bwd(benchmark::State& state) {
  const int64_t R = state.range(0), I = state.range(1), O = state.range(2);
  ipress::set_num_threads(static_cast<int>(state.range(3)));
  const auto x = random_vec(R * I, 1), W = random_vec(O * I, 2), dy = random_vec(R * O, 3);
  std::vector<float> y(R * O), dx(R * I), dW(O * I);
  using ipress::kernels::gemm;
  for (auto _ : state) {
    gemm(false, true, R, O, I, 1.0f, x.data(), I, W.data(), I, 0.0f, y.data(), O);
    gemm(false, false, R, I, O, 1.0f, dy.data(), O, W.data(), I, 0.0f, dx.data(), I);
    gemm(true, false, O, I, R, 1.0f, dy.data(), O, x.data(), I, 0.0f, dW.data(), I);
    benchmark::ClobberMemory();
  }
  report_gflops(state, 6.0 * R * I * O);
}

void gemm_shapes(benchmark::internal::Benchmark* b) {
  for (int t : {1, 2}) {
    b->Args({2048, 2048, 2048, t});
    b->Args({1400, 768, 768, t});    // AST projections, 4 x 350 tokens
    b->Args({1400, 3072, 768, t});   // AST MLP up
    b->Args({1400, 768, 3072, t});   // AST MLP down
    b->Args({64, 3888, 576, t});     // ResNet layer1 3x3 conv as gemm (one image)
    b->Args({512, 504, 4608, t});    // ResNet layer4 3x3 conv, 8 images of 7x9
  }
}

// Batch-1 conv1d of the quick U-Net (64,128,256) at T = 16, 8, 4 and of the paper U-Net (256,512,1024),
// and the deep ResNet-18 stages at batch 1 (few output pixels).
void few_column_shapes(benchmark::internal::Benchmark* b) {
  for (int t : {1, 2}) {
    b->Args({64, 16, 320, t});
    b->Args({128, 8, 640, t});
    b->Args({256, 4, 1280, t});
    b->Args({512, 8, 2560, t});
    b->Args({1024, 4, 5120, t});
    b->Args({256, 16, 1280, t});   // paper U-Net top level at T = 16
    b->Args({256, 63, 2304, t});   // ResNet-18 layer3 3x3 at 108x144, batch 1 (7x9 pixels)
    b->Args({512, 20, 4608, t});   // layer4 3x3 at 108x144 (4x5)
    b->Args({512, 63, 4608, t});   // layer4 3x3 at 216x288 (7x9)
  }
}

BENCHMARK(BM_eigen_gemm)->Apply(few_column_shapes)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_gemm_ipress)->Apply(few_column_shapes)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMicrosecond);
BENCHMARK(BM_eigen_gemm)->Apply(gemm_shapes)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_gemm_ipress)->Apply(gemm_shapes)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_eigen_gemm_t)->Apply(model_shapes)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_gemm_ipress_t)->Apply(model_shapes)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_gemm_ipress_t_medium)->Apply(model_shapes)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_gemm_split)
    ->Args({2048, 2048, 2048, 2})
    ->Args({1400, 768, 768, 2})
    ->Args({1400, 3072, 768, 2})
    ->MeasureProcessCPUTime()->UseRealTime()
    ->Unit(benchmark::kMillisecond);
BENCHMARK(BM_gemm_naive)->Args({128, 128, 128, 1})->Unit(benchmark::kMillisecond);
BENCHMARK(BM_gemm_ipress)->Args({128, 128, 128, 1})->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
BENCHMARK(BM_linear_fwd_bwd)
    ->Args({350, 768, 768, 2})
    ->Args({1400, 768, 768, 2})
    ->Args({1400, 768, 3072, 2})
    ->Args({1400, 3072, 768, 2})
    ->Args({1400, 768, 768, 1})
    ->MeasureProcessCPUTime()->UseRealTime()
    ->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
