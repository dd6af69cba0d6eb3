"""Print a subject's IMU frames from ergostream, written from proto/README.md alone.

usage: python3 subscribe_imu.py [--subject 1] [--count N] [--prefix ergostream_]
Needs: pip install iceoryx2==0.10.0
Prints one line per frame: sequence, timestamp (ns), valid mask, and the waist
sensor's quaternion (w x y z).
"""
import argparse
import ctypes
import os
import sys

import iceoryx2 as iox2

N_SENSORS = 16
WAIST = 6


class ImuSample(ctypes.Structure):
    _fields_ = [
        ("orientation_wxyz", ctypes.c_float * 4),
        ("free_acc_world", ctypes.c_float * 3),
        ("gyro_sensor", ctypes.c_float * 3),
        ("status", ctypes.c_uint32),
        ("reserved", ctypes.c_uint32),
    ]

    @staticmethod
    def type_name() -> str:
        return "ergostream.ImuSample.v1"


class ImuFrame(ctypes.Structure):
    _fields_ = [
        ("sequence", ctypes.c_uint64),
        ("timestamp_ns", ctypes.c_uint64),
        ("subject_id", ctypes.c_uint32),
        ("valid_mask", ctypes.c_uint32),
        ("samples", ImuSample * N_SENSORS),
    ]

    @staticmethod
    def type_name() -> str:
        return "ergostream.ImuFrame.v1"


assert ctypes.sizeof(ImuSample) == 48 and ctypes.sizeof(ImuFrame) == 792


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
        node.service_builder(iox2.ServiceName.new(f"ergostream/{args.subject}/imu"))
        .publish_subscribe(ImuFrame)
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
                q = f.samples[WAIST].orientation_wxyz
                print(f"{f.sequence} {f.timestamp_ns} {f.valid_mask:#06x} {q[0]:.6f} {q[1]:.6f} {q[2]:.6f} {q[3]:.6f}", flush=True)
                seen += 1
                if args.count and seen >= args.count:
                    break
    except iox2.NodeWaitFailure:
        pass  # Ctrl-C / SIGTERM
    return 0


if __name__ == "__main__":
    sys.exit(main())
