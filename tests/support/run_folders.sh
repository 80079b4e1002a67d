# Shell helpers for tests that compare run folders (sourced; the caller defines fail MESSAGE).

# untimed FILE: a CSV file without its timing columns (kerb train's seconds and steps_per_s,
# curves.csv's seconds_* and steps_per_s_*), which differ between any two runs.
untimed() {
  awk -F, 'NR == 1 { for (i = 1; i <= NF; i++) if ($i ~ /^(seconds|steps_per_s)(_|$)/) skip[i] = 1 }
           { line = ""; for (i = 1; i <= NF; i++) if (!skip[i]) line = line (line == "" ? "" : ",") $i; print line }' "$1"
}

# same_run NAME REFERENCE GOT: the finished run in GOT is the one in REFERENCE, byte for byte (final and
# epoch checkpoints, iterations.csv, progress.csv but for its timing columns), and kept nothing of an
# interruption. Prints "ok: NAME" or fails.
same_run() {
  local name="$1" ref="$2" got="$3" ok=1
  cmp -s "$ref/checkpoints/final.kerbckpt" "$got/checkpoints/final.kerbckpt" || { fail "$name: final.kerbckpt differs"; ok=0; }
  cmp -s "$ref/iterations.csv" "$got/iterations.csv" || { fail "$name: iterations.csv differs"; ok=0; }
  cmp -s <(untimed "$ref/progress.csv") <(untimed "$got/progress.csv") || { fail "$name: progress.csv differs"; ok=0; }
  for f in "$ref"/checkpoints/epoch_*.kerbckpt; do
    [ -e "$f" ] || continue
    cmp -s "$f" "$got/checkpoints/$(basename "$f")" || { fail "$name: $(basename "$f") differs"; ok=0; }
  done
  if [ -e "$got/INCOMPLETE" ] || [ -n "$(ls "$got/checkpoints" | grep -v '^epoch_[0-9]*\.kerbckpt$\|^final\.kerbckpt$')" ]; then
    fail "$name: the finished run kept $(ls "$got" "$got/checkpoints" | tr '\n' ' ')"; ok=0
  fi
  [ "$ok" = 1 ] && echo "ok: $name"
}
