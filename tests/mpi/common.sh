# What tests/mpi's scripts share (sourced after kerb= is set): a scratch folder, fail, the MPI launch
# on localhost, and the run-folder comparisons.
failures=0
run=$(mktemp -d)
trap 'rm -rf "$run"' EXIT
fail() { echo "FAIL: $*"; failures=$((failures + 1)); }
# Open MPI refuses root unless told (a CI container runs as root).
if [ "$(id -u)" = 0 ]; then export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1; fi
sanitized=0  # not grep -q: under pipefail, ldd's SIGPIPE would count
if ldd "$kerb" | grep libasan > /dev/null; then sanitized=1; fi
# Under the sanitizers LeakSanitizer is off in what mpirun starts: Open MPI's plugins (dlopen'ed,
# built without frame pointers) leave allocations it can neither name nor suppress. AddressSanitizer
# and UBSan still check every process, LeakSanitizer the runs without MPI here and in tests/cli.
launch=(mpirun --oversubscribe)
if [ "$sanitized" = 1 ]; then launch=(env LSAN_OPTIONS=detect_leaks=0 mpirun --oversubscribe); fi
# mpi N ARGS...: kerb ARGS over N ranks.
mpi() { local n="$1"; shift; "${launch[@]}" -np "$n" "$kerb" "$@"; }
# lines FILE: its line count (0 when it does not exist yet).
lines() { cat "$1" 2> /dev/null | wc -l; }
source "$(dirname "${BASH_SOURCE[0]}")/../support/run_folders.sh"
