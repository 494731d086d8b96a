#pragma once
// The processes of one job: MPI when the library is built with it (IPRESS_MPI) and the process was
// started by an MPI launcher (mpirun, mpiexec, srun), else one process of rank 0 in a job of 1,
// where every call below is a no-op or a copy. Only the calling (main) thread may call these.
//
// Rank 0 is the root: it alone writes outputs, logs and progress. Collectives must be called by
// every rank in the same order; a rank that throws must end the job (main: abort_job), since the
// others would wait for it for ever.
#include <cstdint>
#include <string>
#include <vector>

namespace ipress::dist {

/// True when the library was built with MPI.
bool built_with_mpi();
/// True when the environment says an MPI launcher started this process (OpenMPI's OMPI_COMM_WORLD_SIZE,
/// PMIx's PMIX_RANK, MPICH/Hydra's PMI_RANK, Slurm's PMI_SIZE), checked before MPI_Init, so that a
/// build with MPI run by hand stays one plain process.
bool launched_by_mpi_launcher();

/// Starts the job (MPI_Init_thread, FUNNELED) if both of the above hold; idempotent. Non-root ranks
/// then send stdout and stderr to /dev/null (set IPRESS_MPI_ALL_OUTPUT=1 to keep them), keeping a
/// copy of stderr for error_message. Call finalize() before a normal exit.
void init(int* argc, char*** argv);
void finalize();

int rank();
int size();
inline bool is_root() { return rank() == 0; }
/// True when more than one process takes part.
inline bool active() { return size() > 1; }

/// Writes "ipress: error (rank r of n): message" to the original stderr (the one init() found),
/// whichever rank calls it.
void error_message(const std::string& message);
/// Ends every process of the job with `code` (MPI_Abort), or this one (std::_Exit) without MPI.
[[noreturn]] void abort_job(int code);

/// In-place sum over the ranks of n values, result on every rank.
void allreduce_sum(float* data, int64_t n);
void allreduce_sum(double* data, int64_t n);
void allreduce_sum(int64_t* data, int64_t n);
/// Maximum over the ranks, result on every rank.
int64_t allreduce_max(int64_t value);

/// The root's bytes onto every rank (bytes must be the same count everywhere).
void broadcast(void* data, int64_t bytes);
/// The root's vector onto every rank (any length).
void broadcast(std::vector<int64_t>& values);

/// Every rank's value onto every rank, in rank order.
std::vector<uint64_t> allgather(uint64_t value);
/// Every rank's float block (any lengths) onto every rank, concatenated in rank order.
std::vector<float> allgatherv(const std::vector<float>& mine);

/// Point to point (messages of any length, matched by source and tag).
void send(const std::string& bytes, int dest, int tag);
std::string receive(int source, int tag);

/// A stop request (base/interrupt.h) seen by any rank becomes every rank's (the signal reaches the
/// ranks at different times); returns whether one was made. Every rank must call it at the same point.
bool agree_on_stop();

/// Which of n items (or rows) rank r of size takes: the contiguous block [begin, end) with the
/// first n % size ranks one longer.
struct Slice {
  int64_t begin = 0, end = 0;
  int64_t count() const { return end - begin; }
};
Slice block_of(int64_t n, int r = rank(), int ranks = size());

/// Seconds spent in allreduce_sum so far on this rank (for reports). With
/// IPRESS_MPI_PROFILE=1 each allreduce is preceded by a timed barrier, so that wait_seconds is the
/// time this rank waited for the slowest one and allreduce_seconds the reduction alone.
struct CommStats {
  double allreduce_seconds = 0, wait_seconds = 0;
};
CommStats comm_stats();

}  // namespace ipress::dist
