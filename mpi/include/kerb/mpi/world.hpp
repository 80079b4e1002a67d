// The processes of one kerb command. Started by an MPI launcher (mpirun, mpiexec, Slurm's srun), a
// kerb command is one rank of the MPI world; started alone, it is rank 0 of a world of one and MPI is
// never initialized, so every command behaves exactly as without MPI.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "kerb/agents/collective.hpp"

namespace kerb::mpi {

/// Whether an MPI launcher started this process: its environment names the world (Open MPI's
/// OMPI_COMM_WORLD_SIZE, PMIx's PMIX_RANK, or PMI's PMI_SIZE, as srun sets them).
bool launched_by_mpi();

/// Whether the environment entry `entry` ("NAME=value") is one of the launcher's (OMPI_*, PMIX_*,
/// PMI_*): a process kerb starts itself (kerb compare's runs) must not see them, or it would take
/// itself for a rank of the world.
bool is_launcher_variable(std::string_view entry);

/// MPI for the lifetime of main(): initialized (MPI_THREAD_FUNNELED: only the main thread calls MPI)
/// when launched_by_mpi(), finalized on destruction; nothing otherwise.
class Session {
 public:
  /// Initializes MPI when launched by an MPI launcher.
  Session(int& argc, char**& argv);
  /// Finalizes MPI if it was initialized.
  ~Session();
  Session(const Session&) = delete;
  Session& operator=(const Session&) = delete;
};

/// This process's rank in the world (0 without MPI).
int rank();
/// Ranks in the world (1 without MPI).
int size();

/// Sends `text` to rank `to` with message tag `tag` (blocking until the buffer may be reused).
void send(int to, int tag, std::string_view text);
/// Whether a message from another rank is waiting; if so sets `from` and `tag` (never blocks).
bool probe(int& from, int& tag);
/// A message from another rank.
struct Message {
  int tag = 0;       ///< its tag
  std::string text;  ///< its bytes
};
/// Receives the next message from rank `from`, whatever its tag (blocking).
Message receive(int from);
/// Rank 0's `text` on every rank.
std::string broadcast(const std::string& text);
/// The world's ranks as the ranks of one training run (kerb train under mpirun).
class WorldCollective : public agents::Collective {
 public:
  /// This process's rank.
  int rank() const override { return mpi::rank(); }
  /// Ranks in the world.
  int size() const override { return mpi::size(); }
  /// MPI_Allgatherv of every rank's bytes.
  std::vector<std::string> all_gather(const std::string& mine) const override;
};

/// The cores this process may run on (its CPU affinity: mpirun binds each rank to one core by default).
int bound_cores();
/// Lets this process (and the processes it starts from now on) run on every online core again, undoing
/// the launcher's binding (kerb compare's ranks start runs of their own and evaluate on every core).
void release_binding();

/// Whether this process has exchanged a message with another rank yet (an error before that leaves no
/// rank waiting for this one).
bool communicated();

/// Ends every rank of the world with exit code `code` (after an error the others cannot learn of).
[[noreturn]] void abort(int code);

}  // namespace kerb::mpi
