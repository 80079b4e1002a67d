#!/usr/bin/env python3
"""Every kerb command line in the README and docs/ parses with the real CLI, so the docs cannot
drift from `kerb VERB --help`.

    /usr/bin/python3 tests/cli/docs_commands_test.py KERB [ROOT]

Finds each `kerb VERB ...` in the Markdown files' code blocks and inline code (ROOT/README.md and
ROOT/docs/*.md; ROOT defaults to the repository holding this script) and checks:

- the verb exists;
- every `--option` it names is one of that verb's options (read from `KERB help VERB`);
- a command written to be copied, `build/release/kerb VERB ...` without a synopsis' brackets,
  ellipses or shell variables, parses: `KERB_CHECK_ARGS=1 KERB VERB ...` exits 0 (kerb then parses
  and checks the arguments and stops before running anything).

Prints every failure with its file and line; exits 1 if there is one, 2 on a usage error.
Needs only the standard library.
"""
import glob
import os
import re
import shlex
import subprocess
import sys

VERB_LINE = re.compile(r"(?:build/release/)?\bkerb ([a-z]+)\b([^`]*)")
SHELL_STOP = {"&&", "||", "|", ";", ">", ">>", "2>", "2>&1", "&", "#"}


def commands(path):
    """(line number, runnable, verb, argument text) for each kerb command in a Markdown file."""
    out = []
    in_block = False
    pending = ""
    with open(path) as f:
        lines = f.read().split("\n")
    for number, line in enumerate(lines, 1):
        if line.lstrip().startswith("```"):
            in_block = not in_block
            continue
        if in_block:
            text = pending + line
            if text.endswith("\\"):
                pending = text[:-1] + " "
                continue
            pending = ""
            spans = [text]
        else:
            spans = re.findall(r"`([^`]+)`", line)
        for span in spans:
            for m in VERB_LINE.finditer(span):
                start = m.start()
                runnable = span[start:].startswith("build/release/kerb ")
                out.append((number, runnable, m.group(1), m.group(2)))
    return out


def tokens(args):
    try:
        words = shlex.split(args, comments=False)
    except ValueError:
        words = args.split()
    kept = []
    for w in words:
        if w in SHELL_STOP or w.startswith("#"):
            break
        kept.append(w)
    return kept


def options_of(kerb, verb, cache):
    if verb not in cache:
        r = subprocess.run([kerb, "help", verb], capture_output=True, text=True)
        cache[verb] = None if r.returncode != 0 else set(re.findall(r"(--[a-z][a-z0-9-]*)", r.stdout))
    return cache[verb]


def main():
    if len(sys.argv) not in (2, 3):
        print(__doc__, file=sys.stderr)
        return 2
    kerb = os.path.abspath(sys.argv[1])
    root = sys.argv[2] if len(sys.argv) == 3 else os.path.dirname(os.path.dirname(os.path.dirname(
        os.path.abspath(__file__))))
    files = [os.path.join(root, "README.md")] + sorted(glob.glob(os.path.join(root, "docs", "*.md")))
    cache = {}
    failures = []
    checked = parsed = 0
    for path in files:
        rel = os.path.relpath(path, root)
        for number, runnable, verb, args in commands(path):
            where = f"{rel}:{number}: kerb {verb}{args}"
            options = options_of(kerb, verb, cache)
            if options is None:
                failures.append(f"{where}\n  no verb '{verb}' (kerb help {verb} fails)")
                continue
            words = tokens(args)
            checked += 1
            # Options anywhere in the kept words, also inside a synopsis' brackets ("[--seed S]").
            for name in re.findall(r"(?<![\w-])(--[a-z][a-z0-9-]*)", " ".join(words)):
                if name not in options:
                    failures.append(f"{where}\n  kerb {verb} has no option {name}")
            synopsis = any(c in args for c in "[]$") or "..." in args or any("|" in w for w in words)
            if runnable and not synopsis:
                r = subprocess.run([kerb, verb, *words], capture_output=True, text=True,
                                   env={**os.environ, "KERB_CHECK_ARGS": "1"}, cwd=root)
                parsed += 1
                if r.returncode != 0:
                    failures.append(f"{where}\n  does not parse (exit {r.returncode}): "
                                    + (r.stderr or r.stdout).strip().replace("\n", "\n  "))
    for f in failures:
        print(f)
    print(f"{checked} kerb command lines in {len(files)} files checked against their verbs' options, "
          f"{parsed} parsed by kerb; {len(failures)} failures")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
