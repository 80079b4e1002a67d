#!/usr/bin/env python3
"""The mean of several checkpoints' policies, as train.policy_average_fraction delivers it: for
choosing the averaging window after a run, from its epoch checkpoints (train.checkpoint_every = 1).

    /usr/bin/python3 scripts/average_checkpoints.py OUT.kerbckpt IN.kerbckpt [IN.kerbckpt ...]
    /usr/bin/python3 scripts/average_checkpoints.py --last W --run RUN_DIR [--out NAME.kerbckpt]

The first form writes OUT: the first input with its policy parameters replaced by the mean of all
inputs' (everything else, the critics and normalizer included, is the first input's). The second
averages the last W epoch checkpoints of RUN_DIR/checkpoints (epoch_NNNN.kerbckpt) into
RUN_DIR/checkpoints/NAME (default average_last_W.kerbckpt), where `kerb eval --checkpoint` finds the
run's config.toml. The inputs must have the same policy sizes. The checkpoint layout is the one
agents/include/kerb/agents/checkpoint.hpp documents: the policy block follows the magic and the
format version, and a FNV-1a hash of every byte before it ends the file (recomputed here).

The mean is a plain sum over the inputs divided by their number; the trainer keeps a running mean,
so the two agree to rounding (the evaluation figures of docs/intersection.md, "Step 9", agree to the
printed digit). Needs only the standard library. Exits with status 2 on a usage error.
"""
import argparse
import os
import re
import struct
import sys


def fnv1a64(data):
    h = 0xCBF29CE484222325
    for byte in data:
        h ^= byte
        h = (h * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def policy_block(path):
    """(bytes, offset of the policy parameters, their count) of a checkpoint file."""
    with open(path, "rb") as f:
        data = f.read()
    if len(data) < 20 or data[:8] != b"KERBCKPT":
        raise ValueError(f"{path}: not a kerb checkpoint (no KERBCKPT magic)")
    if struct.unpack_from("<Q", data, len(data) - 8)[0] != fnv1a64(data[:-8]):
        raise ValueError(f"{path}: its hash does not match its contents (damaged file)")
    o = 12  # magic, u32 version
    _obs, act, hidden = struct.unpack_from("<QQQ", data, o)
    o += 24 + 8 * hidden + 24 + 16 * act  # hidden widths; init_std, std_floor, output_scale; bounds
    (count,) = struct.unpack_from("<Q", data, o)
    o += 8
    if o + 8 * count > len(data):
        raise ValueError(f"{path}: truncated policy parameters")
    return data, o, count


def average(out, inputs):
    base, offset, count = policy_block(inputs[0])
    total = [0.0] * count
    for path in inputs:
        data, o, c = policy_block(path)
        if (o, c) != (offset, count):
            raise ValueError(f"{path}: its policy's sizes differ from {inputs[0]}'s")
        for i, v in enumerate(struct.unpack_from(f"<{count}d", data, o)):
            total[i] += v
    body = bytearray(base[:-8])
    struct.pack_into(f"<{count}d", body, offset, *(t / len(inputs) for t in total))
    body += struct.pack("<Q", fnv1a64(bytes(body)))
    tmp = out + ".tmp"
    with open(tmp, "wb") as f:
        f.write(body)
    os.replace(tmp, out)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="*", help="OUT.kerbckpt IN.kerbckpt [IN.kerbckpt ...]")
    parser.add_argument("--last", type=int, help="average the last W epoch checkpoints of --run")
    parser.add_argument("--run", help="a kerb train run folder")
    parser.add_argument("--out", help="output file name inside RUN/checkpoints (with --last)")
    args = parser.parse_args()
    if args.last is not None:
        if not args.run or args.files or args.last < 1:
            parser.error("--last W needs --run RUN_DIR, W >= 1 and no positional files")
        folder = os.path.join(args.run, "checkpoints")
        epochs = sorted(f for f in os.listdir(folder) if re.fullmatch(r"epoch_\d{4,}\.kerbckpt", f))
        if len(epochs) < args.last:
            parser.error(f"{folder} holds {len(epochs)} epoch checkpoints, fewer than --last {args.last}")
        inputs = [os.path.join(folder, f) for f in epochs[-args.last:]]
        out = os.path.join(folder, args.out or f"average_last_{args.last}.kerbckpt")
    else:
        if len(args.files) < 2:
            parser.error("give OUT.kerbckpt and at least one input checkpoint")
        out, inputs = args.files[0], args.files[1:]
    try:
        average(out, inputs)
    except (OSError, ValueError) as e:
        print(f"average_checkpoints.py: {e}", file=sys.stderr)
        return 2
    print(f"{out}: the mean of {len(inputs)} policies ({os.path.basename(inputs[0])} .. {os.path.basename(inputs[-1])})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
