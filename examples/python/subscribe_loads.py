"""Print a subject's L5/S1 loads from the ergostream service, written from
proto/README.md alone.

usage: python3 subscribe_loads.py [--subject 1] [--count N] [--prefix ergostream_]
Needs: pip install iceoryx2==0.10.0
Prints one line per frame: sequence, estimate time (ns), hand load (kg), L5/S1
extension, lateral flexion, twist (N m) and compression (N).
"""
import argparse
import ctypes
import os
import sys

import iceoryx2 as iox2

N_JOINT_VARIABLES = 38
N_NAMED_OUTPUTS = 42
N_FRAMES = 49


class LoadFrame(ctypes.Structure):
    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("estimate_time_ns", ctypes.c_uint64),
        ("delay_ns", ctypes.c_uint64),
        ("subject_id", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("hand_load_kg", ctypes.c_double),
        ("l5s1_compression_n", ctypes.c_double),
        ("named", ctypes.c_double * N_NAMED_OUTPUTS),
        ("tau", ctypes.c_double * N_JOINT_VARIABLES),
        ("force_frame", (ctypes.c_double * 3) * N_FRAMES),
        ("moment_frame", (ctypes.c_double * 3) * N_FRAMES),
    ]

    @staticmethod
    def type_name() -> str:
        return "ergostream.LoadFrame.v1"


assert ctypes.sizeof(LoadFrame) == 3048


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--subject", type=int, default=1)
    ap.add_argument("--count", type=int, default=0, help="stop after N frames (0: run until Ctrl-C)")
    ap.add_argument("--prefix", default=os.environ.get("ERGOSTREAM_IPC_PREFIX", "ergostream_"))
    args = ap.parse_args()

    config = iox2.config.default()
    config.global_cfg.prefix = iox2.FileName.new(args.prefix)
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    service = (
        node.service_builder(iox2.ServiceName.new(f"ergostream/{args.subject}/loads"))
        .publish_subscribe(LoadFrame)
        .enable_safe_overflow(True)
        .history_size(50)
        .subscriber_max_buffer_size(64)
        .max_publishers(4)
        .max_subscribers(16)
        .max_nodes(40)
        .open_or_create()
    )
    subscriber = service.subscriber_builder().create()
    print(f"subject {args.subject}: subscribed, waiting for frames", file=sys.stderr, flush=True)
    seen = 0
    try:
        while args.count == 0 or seen < args.count:
            node.wait(iox2.Duration.from_millis(5))
            while True:
                sample = subscriber.receive()
                if sample is None:
                    break
                f = sample.payload().contents
                print(
                    f"{f.sequence} {f.estimate_time_ns} {f.hand_load_kg:.3f} "
                    f"{f.named[0]:.6f} {f.named[1]:.6f} {f.named[2]:.6f} {f.l5s1_compression_n:.3f}",
                    flush=True,
                )
                seen += 1
                if args.count and seen >= args.count:
                    break
    except iox2.NodeWaitFailure:
        pass  # Ctrl-C / SIGTERM
    return 0


if __name__ == "__main__":
    sys.exit(main())
