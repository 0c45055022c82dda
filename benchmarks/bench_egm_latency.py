"""EGM receive-to-reply latency on loopback: how long the robot waits for our answer.

A client process plays the robot: every cycle it sends an EgmRobot to a running EgmSession (its own
reply thread, as in the station) and times until the EgmSensor reply is back. That round trip
bounds the session's receive-to-reply time from above (it adds two loopback hops). Prints
median, p99 and max against the targets (median < 0.5 ms, p99 < 2 ms); --record writes the
median into docs/performance.md's headline figures and the README's copy.

    python benchmarks/bench_egm_latency.py [--messages 2000] [--cycle-ms 4] [--record]
"""

import argparse
import multiprocessing
import socket
import time

import numpy as np

from tipdrake.hardware.egm_messages import decode_sensor_message, encode_robot_message
from tipdrake.hardware.egm_session import EgmSession, EgmSessionConfig
from tipdrake.reproduce.readme import publish_headline


def _robot(address: tuple[str, int], messages: int, cycle_s: float, out) -> None:
    """The robot side, in its own process (as on a real controller: no shared GIL)."""
    q = np.array([0.0, 0.2, -0.2, 0.0, 0.6, 0.0])
    robot = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    robot.bind(("127.0.0.1", 0))
    robot.settimeout(0.5)
    latencies = []
    next_cycle = time.perf_counter()
    for seqno in range(messages):
        data = encode_robot_message(seqno + 1, 4 * seqno, q, q, seqno * cycle_s)
        t_send = time.perf_counter()
        robot.sendto(data, address)
        decode_sensor_message(robot.recv(65535))
        latencies.append(time.perf_counter() - t_send)
        next_cycle += cycle_s
        time.sleep(max(0.0, next_cycle - time.perf_counter()))
    robot.close()
    out.put(latencies)


def measure(messages: int, cycle_s: float) -> np.ndarray:
    with EgmSession(EgmSessionConfig(port=0, comm_timeout_s=1.0)) as session:
        session.start()
        results = multiprocessing.Queue()
        robot = multiprocessing.Process(
            target=_robot, args=(session.local_address, messages, cycle_s, results)
        )
        robot.start()
        latencies = np.array(results.get(timeout=messages * cycle_s + 30.0))
        robot.join()
        assert session.status().counters.replies == messages
    return latencies


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=2000)
    parser.add_argument("--cycle-ms", type=float, default=4.0)
    parser.add_argument("--record", action="store_true", help="write the headline figure")
    args = parser.parse_args()
    latencies_ms = measure(args.messages, args.cycle_ms * 1e-3) * 1e3
    median, p99 = np.percentile(latencies_ms, [50, 99])
    print(
        f"EGM round trip over {len(latencies_ms)} messages at {args.cycle_ms:g} ms: "
        f"median {median:.3f} ms, p99 {p99:.3f} ms, max {latencies_ms.max():.3f} ms "
        f"(targets: median < 0.5 ms, p99 < 2 ms)"
    )
    if args.record:
        figure = f"median {median:.2f} ms (p99 {p99:.2f} ms), this machine"
        performance = publish_headline("EGM receive-to-reply", figure)
        print(f"recorded in {performance} and README.md")


if __name__ == "__main__":
    main()
