#include "ipress/base/dist.h"

#include <fcntl.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <cstring>

#include "ipress/base/error.h"
#include "ipress/base/interrupt.h"

#ifdef IPRESS_HAVE_MPI
// the C interface only (OpenMPI's and MPICH's headers add deprecated C++ bindings otherwise)
#define OMPI_SKIP_MPICXX 1
#define MPICH_SKIP_MPICXX 1
#include <mpi.h>
#endif

namespace ipress::dist {
namespace {

int g_rank = 0, g_size = 1;
bool g_mpi = false;   // MPI_Init was called by init()
int g_stderr = 2;     // the stderr the launcher gave this process
CommStats g_stats;

#ifdef IPRESS_HAVE_MPI
void check(int rc, const char* what) {
  if (rc == MPI_SUCCESS) return;
  char text[MPI_MAX_ERROR_STRING];
  int len = 0;
  MPI_Error_string(rc, text, &len);
  throw Error(std::string("MPI ") + what + " failed on rank " + std::to_string(g_rank) + ": " + std::string(text, size_t(len)));
}

// MPI counts are int: long messages go in pieces of at most 2^30 elements.
constexpr int64_t kPiece = int64_t(1) << 30;

template <typename T>
void allreduce_typed(T* data, int64_t n, MPI_Datatype type) {
  if (!g_mpi || g_size == 1 || n == 0) return;
  static const bool profile = std::getenv("IPRESS_MPI_PROFILE") && std::string(std::getenv("IPRESS_MPI_PROFILE")) == "1";
  if (profile) {
    const auto w0 = std::chrono::steady_clock::now();
    check(MPI_Barrier(MPI_COMM_WORLD), "Barrier");
    g_stats.wait_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - w0).count();
  }
  const auto t0 = std::chrono::steady_clock::now();
  for (int64_t at = 0; at < n; at += kPiece)
    check(MPI_Allreduce(MPI_IN_PLACE, data + at, int(std::min(kPiece, n - at)), type, MPI_SUM, MPI_COMM_WORLD), "Allreduce");
  g_stats.allreduce_seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}
#endif

}  // namespace

bool built_with_mpi() {
#ifdef IPRESS_HAVE_MPI
  return true;
#else
  return false;
#endif
}

bool launched_by_mpi_launcher() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMIX_RANK", "PMI_RANK", "PMI_SIZE"})
    if (std::getenv(v)) return true;
  return false;
}

void init(int* argc, char*** argv) {
#ifdef IPRESS_HAVE_MPI
  if (g_mpi || !launched_by_mpi_launcher()) return;
  int provided = 0;
  check(MPI_Init_thread(argc, argv, MPI_THREAD_FUNNELED, &provided), "Init_thread");
  g_mpi = true;
  MPI_Comm_rank(MPI_COMM_WORLD, &g_rank);
  MPI_Comm_size(MPI_COMM_WORLD, &g_size);
  // Errors come back as codes (check() turns them into ipress::Error) instead of aborting inside MPI.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  g_stderr = ::dup(2);
  if (g_rank != 0 && !std::getenv("IPRESS_MPI_ALL_OUTPUT")) {
    const int null = ::open("/dev/null", O_WRONLY);
    if (null >= 0) {
      std::fflush(stdout);
      std::fflush(stderr);
      ::dup2(null, 1);
      ::dup2(null, 2);
      ::close(null);
    }
  }
#else
  (void)argc;
  (void)argv;
#endif
}

void finalize() {
#ifdef IPRESS_HAVE_MPI
  if (!g_mpi) return;
  std::fflush(stdout);
  std::fflush(stderr);
  MPI_Finalize();
  g_mpi = false;
#endif
}

int rank() { return g_rank; }
int size() { return g_size; }

void error_message(const std::string& message) {
  std::string line = "ipress: error";
  if (g_size > 1) line += " (rank " + std::to_string(g_rank) + " of " + std::to_string(g_size) + ")";
  line += ": " + message + "\n";
  std::fflush(stdout);
  std::fflush(stderr);
  ssize_t w = ::write(g_stderr, line.data(), line.size());
  (void)w;
}

void abort_job(int code) {
  std::fflush(stdout);
  std::fflush(stderr);
#ifdef IPRESS_HAVE_MPI
  if (g_mpi && g_size > 1) MPI_Abort(MPI_COMM_WORLD, code);
#endif
  std::_Exit(code);
}

void allreduce_sum(float* data, int64_t n) {
#ifdef IPRESS_HAVE_MPI
  allreduce_typed(data, n, MPI_FLOAT);
#else
  (void)data, (void)n;
#endif
}
void allreduce_sum(double* data, int64_t n) {
#ifdef IPRESS_HAVE_MPI
  allreduce_typed(data, n, MPI_DOUBLE);
#else
  (void)data, (void)n;
#endif
}
void allreduce_sum(int64_t* data, int64_t n) {
#ifdef IPRESS_HAVE_MPI
  allreduce_typed(data, n, MPI_INT64_T);
#else
  (void)data, (void)n;
#endif
}

int64_t allreduce_max(int64_t value) {
#ifdef IPRESS_HAVE_MPI
  if (g_mpi && g_size > 1)
    check(MPI_Allreduce(MPI_IN_PLACE, &value, 1, MPI_INT64_T, MPI_MAX, MPI_COMM_WORLD), "Allreduce(max)");
#endif
  return value;
}

void broadcast(void* data, int64_t bytes) {
#ifdef IPRESS_HAVE_MPI
  if (!g_mpi || g_size == 1) return;
  auto* p = static_cast<char*>(data);
  for (int64_t at = 0; at < bytes; at += kPiece)
    check(MPI_Bcast(p + at, int(std::min(kPiece, bytes - at)), MPI_BYTE, 0, MPI_COMM_WORLD), "Bcast");
#else
  (void)data, (void)bytes;
#endif
}

void broadcast(std::vector<int64_t>& values) {
  if (g_size == 1) return;
  int64_t n = int64_t(values.size());
  broadcast(&n, sizeof n);
  values.resize(size_t(n));
  broadcast(values.data(), n * int64_t(sizeof(int64_t)));
}

std::vector<uint64_t> allgather(uint64_t value) {
  std::vector<uint64_t> all(size_t(g_size), value);
#ifdef IPRESS_HAVE_MPI
  if (g_mpi && g_size > 1)
    check(MPI_Allgather(&value, 1, MPI_UINT64_T, all.data(), 1, MPI_UINT64_T, MPI_COMM_WORLD), "Allgather");
#endif
  return all;
}

std::vector<float> allgatherv(const std::vector<float>& mine) {
#ifdef IPRESS_HAVE_MPI
  if (g_mpi && g_size > 1) {
    const std::vector<uint64_t> counts = allgather(uint64_t(mine.size()));
    std::vector<int> recv(static_cast<size_t>(g_size)), displ(static_cast<size_t>(g_size));
    int64_t total = 0;
    for (int r = 0; r < g_size; ++r) {
      if (total + int64_t(counts[size_t(r)]) > kPiece) throw Error("dist::allgatherv: more than 2^30 values");
      recv[size_t(r)] = int(counts[size_t(r)]);
      displ[size_t(r)] = int(total);
      total += int64_t(counts[size_t(r)]);
    }
    std::vector<float> all(static_cast<size_t>(total));
    check(MPI_Allgatherv(mine.data(), int(mine.size()), MPI_FLOAT, all.data(), recv.data(), displ.data(), MPI_FLOAT,
                         MPI_COMM_WORLD),
          "Allgatherv");
    return all;
  }
#endif
  return mine;
}

void send(const std::string& bytes, int dest, int tag) {
#ifdef IPRESS_HAVE_MPI
  if (!g_mpi) throw Error("dist::send outside an MPI job");
  int64_t n = int64_t(bytes.size());
  check(MPI_Send(&n, 1, MPI_INT64_T, dest, tag, MPI_COMM_WORLD), "Send");
  for (int64_t at = 0; at < n; at += kPiece)
    check(MPI_Send(bytes.data() + at, int(std::min(kPiece, n - at)), MPI_BYTE, dest, tag, MPI_COMM_WORLD), "Send");
#else
  (void)bytes, (void)dest, (void)tag;
  throw Error("dist::send: built without MPI");
#endif
}

std::string receive(int source, int tag) {
#ifdef IPRESS_HAVE_MPI
  if (!g_mpi) throw Error("dist::receive outside an MPI job");
  int64_t n = 0;
  check(MPI_Recv(&n, 1, MPI_INT64_T, source, tag, MPI_COMM_WORLD, MPI_STATUS_IGNORE), "Recv");
  std::string bytes(size_t(n), '\0');
  for (int64_t at = 0; at < n; at += kPiece)
    check(MPI_Recv(bytes.data() + at, int(std::min(kPiece, n - at)), MPI_BYTE, source, tag, MPI_COMM_WORLD,
                   MPI_STATUS_IGNORE),
          "Recv");
  return bytes;
#else
  (void)source, (void)tag;
  throw Error("dist::receive: built without MPI");
#endif
}

bool agree_on_stop() {
  if (g_size > 1) {
    const int64_t signal = allreduce_max(stop_signal() > 0 ? stop_signal() : stop_requested() ? 2 : 0);
    if (signal > 0 && !stop_requested()) request_stop(int(signal));
  }
  return stop_requested();
}

Slice block_of(int64_t n, int r, int ranks) {
  const int64_t base = n / ranks, extra = n % ranks;
  Slice s;
  s.begin = r * base + std::min<int64_t>(r, extra);
  s.end = s.begin + base + (r < extra ? 1 : 0);
  return s;
}

CommStats comm_stats() { return g_stats; }

}  // namespace ipress::dist
