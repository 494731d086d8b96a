// FMA peak of the cores: independent chains of AVX-512 (or AVX2) fused multiply-adds, enough
// chains to hide the FMA latency on two ports. The ceiling every other bench is compared with.
// BM_bf16_dot_peak: the same with VDPBF16PS (AVX512_BF16: two bfloat16 products per float32 lane
// and instruction), the ceiling of MatmulPrecision::kMedium's GEMM.
// BM_stream_read: one thread reading a 256 MiB buffer (far past the caches) in R interleaved row
// streams of 64-byte vectors, as the few-column kernel reads a batch-1 U-Net's weights: the
// memory ceiling of the batch-1 rows (dp_act_paper_k8_t1 reads ~2 GB of weights per act).
// gcc 12 warns falsely inside its own _mm512_reduce_add_ps.
#pragma GCC diagnostic ignored "-Wuninitialized"
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#include <benchmark/benchmark.h>
#include <immintrin.h>
#include <omp.h>

#include <cstdlib>

namespace {

constexpr int kChains = 16;
constexpr long kIters = 1 << 20;

#if defined(__AVX512F__)
constexpr int kLanes = 16;
double fma_loop(float seed) {
  __m512 acc[kChains];
  for (int c = 0; c < kChains; ++c) acc[c] = _mm512_set1_ps(seed + c);
  const __m512 a = _mm512_set1_ps(0.999999f), b = _mm512_set1_ps(1e-7f);
  for (long i = 0; i < kIters; ++i)
    for (int c = 0; c < kChains; ++c) acc[c] = _mm512_fmadd_ps(acc[c], a, b);
  __m512 s = acc[0];
  for (int c = 1; c < kChains; ++c) s = _mm512_add_ps(s, acc[c]);
  return _mm512_reduce_add_ps(s);
}
#else
constexpr int kLanes = 8;
double fma_loop(float seed) {
  __m256 acc[kChains];
  for (int c = 0; c < kChains; ++c) acc[c] = _mm256_set1_ps(seed + c);
  const __m256 a = _mm256_set1_ps(0.999999f), b = _mm256_set1_ps(1e-7f);
  for (long i = 0; i < kIters; ++i)
    for (int c = 0; c < kChains; ++c) acc[c] = _mm256_fmadd_ps(acc[c], a, b);
  __m256 s = acc[0];
  for (int c = 1; c < kChains; ++c) s = _mm256_add_ps(s, acc[c]);
  alignas(32) float out[8];
  _mm256_store_ps(out, s);
  double r = 0;
  for (float v : out) r += v;
  return r;
}
#endif

// Runs loop on state.range(0) threads; flops_per_step = FLOP of one instruction of one chain.
void run_peak(benchmark::State& state, double (*loop)(float), double flops_per_step) {
  const int threads = static_cast<int>(state.range(0));
  for (auto _ : state) {
    double sink = 0;
#pragma omp parallel num_threads(threads) reduction(+ : sink)
    sink += loop(static_cast<float>(omp_get_thread_num()));
    benchmark::DoNotOptimize(sink);
  }
  const double flops = flops_per_step * kChains * double(kIters) * threads;
  state.counters["GFLOPS"] =
      benchmark::Counter(flops * state.iterations() / 1e9, benchmark::Counter::kIsRate);
}

void BM_fma_peak(benchmark::State& state) {
  run_peak(state, fma_loop, 2.0 * kLanes);
  state.SetLabel(kLanes == 16 ? "AVX-512" : "AVX2");
}
BENCHMARK(BM_fma_peak)->Arg(1)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);

#if defined(__AVX512BF16__)
double bf16_dot_loop(float seed) {
  __m512 acc[kChains];
  for (int c = 0; c < kChains; ++c) acc[c] = _mm512_set1_ps(seed + c);
  // bfloat16 1.0 (0x3F80) and 1e-3 (0x3A83) in every 16-bit lane
  const __m512bh a = reinterpret_cast<__m512bh>(_mm512_set1_epi16(0x3F80));
  const __m512bh b = reinterpret_cast<__m512bh>(_mm512_set1_epi16(0x3A83));
  for (long i = 0; i < kIters; ++i)
    for (int c = 0; c < kChains; ++c) acc[c] = _mm512_dpbf16_ps(acc[c], a, b);
  __m512 s = acc[0];
  for (int c = 1; c < kChains; ++c) s = _mm512_add_ps(s, acc[c]);
  return _mm512_reduce_add_ps(s);
}

void BM_bf16_dot_peak(benchmark::State& state) {
  run_peak(state, bf16_dot_loop, 2.0 * 32);  // 16 lanes x 2 products, each with its addition
}
BENCHMARK(BM_bf16_dot_peak)->Arg(1)->Arg(2)->MeasureProcessCPUTime()->UseRealTime()->Unit(benchmark::kMillisecond);
#endif

#if defined(__AVX512F__)
// Arg: streams. The buffer is split into that many rows, read 64 bytes of each row in turn.
void BM_stream_read(benchmark::State& state) {
  const int streams = static_cast<int>(state.range(0));
  const size_t bytes = size_t(256) << 20, floats = bytes / sizeof(float);
  float* a = static_cast<float*>(std::aligned_alloc(64, bytes));
  for (size_t i = 0; i < floats; ++i) a[i] = 1.0f;  // touched: mapped before the timing
  const size_t row = floats / static_cast<size_t>(streams);
  for (auto _ : state) {
    __m512 acc[8];
    for (int s = 0; s < 8; ++s) acc[s] = _mm512_setzero_ps();
    for (size_t k = 0; k + 16 <= row; k += 16)
      for (int s = 0; s < streams; ++s) acc[s] = _mm512_add_ps(acc[s], _mm512_load_ps(a + s * row + k));
    __m512 t = acc[0];
    for (int s = 1; s < streams; ++s) t = _mm512_add_ps(t, acc[s]);
    benchmark::DoNotOptimize(_mm512_reduce_add_ps(t));
  }
  std::free(a);
  state.counters["GBps"] = benchmark::Counter(double(bytes) * state.iterations() / 1e9, benchmark::Counter::kIsRate);
}
BENCHMARK(BM_stream_read)->Arg(1)->Arg(4)->Arg(6)->Arg(8)->UseRealTime()->Unit(benchmark::kMillisecond);
#endif

}  // namespace

BENCHMARK_MAIN();
