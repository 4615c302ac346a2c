"""Flight recorder throughput: the bag writer alone, and the recorder process over DDS.

1. Writer: pre-serialized nav_msgs/Odometry payloads written with
   ``ground_station.recording.BagWriter`` (MCAP and sqlite3, flushed every 1000 messages; and
   MCAP in batches of 5 with ``write_many``, as the recorder's drain writes),
   against the peer in the same run: the ``mcap`` library's own writer (chunked, no
   compression) writing the same payloads. Prints messages/s and the ratio.
2. Recorder: recorder processes recording a team of N drones (default 6, 50 and 100) for
   ``--seconds`` while ``--publishers`` separate processes publish at the show rates (per
   drone: UWB pose, ground truth and setpoint at 50 Hz, tracking status and MAVLink odometry
   at 10 Hz, MAVLink state at 2 Hz: 172 messages per drone-second; payloads pre-serialized,
   each stamped with its publication time). Every recorder configuration (``--configs``:
   ``new``, the installed recorder, and ``old``, the recorder node and bag writer of
   ``--baseline`` loaded from git, each optionally with parameters) records at the same time,
   fed by the same publishers, so the machine's load falls on all of them alike. For each it
   prints:

   * the load offered and what the bag holds: the share recorded of every kind of topic (the
     best-effort ones over DDS may drop samples; a complete recording is 100 %), and whether
     the bag closed complete (``metadata.yaml``, MCAP summary);
   * the delivery latency: from a message's stamp (its publication) to its DDS reception
     time, the bag timestamp (p50, p95, max over the 50 Hz topics), ms. A recorder that falls
     behind shows here first, as its DDS threads queue;
   * the write delay (recorders that log their drain figures at close): how long after its
     reception a message is at the latest written, the drain period plus the p95 and the
     longest drain, ms;
   * the recorder's CPU: share of one core, split into its Python thread (taking and writing)
     and the middleware's threads (receiving), and microseconds per recorded message;
   * how the losses fall in time (:func:`burstiness`): the share of the lost 50 Hz messages in
     the worst 5 % of 0.1 s windows (0.05-0.1: spread evenly; near 1: in bursts).

   * whether each topic's messages are in the bag in the order they were published.

   A configuration ``new:env.NAME=VALUE`` sets an environment variable of that recorder
   instead of a parameter (``new:env.FASTDDS_BUILTIN_TRANSPORTS=``: without the recorder's
   Fast DDS profile). With ``--profile`` the last configuration records the largest team
   once more, alone, under py-spy (native frames; cProfile when py-spy is not installed), and
   the functions its Python thread spent its time in while spinning are printed.

The load average of the machine is printed with each team size.

Usage: tools/with_env python bench/recorder_throughput.py [--seconds S] [--drones 6 50 100]
       [--configs old new new:drain_period=0.05 new:executor=events] [--baseline 00d4bc1]
       [--publishers 2] [--profile]
"""

import argparse
import json
import os
import pstats
import re
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time

import numpy as np

RATES = {'uwb_pose': 50, 'ground_truth': 50, 'setpoint_accel': 50, 'tracking': 10,
         'mavlink_odom': 10, 'mavlink_state': 2}
TICK = 50.0
TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
#: The recorder before issue 15's batching work (main at this commit): ``--baseline``.
BASELINE = '00d4bc1'
#: The files of the old recorder loaded from git, and the import each must see renamed.
OLD_FILES = {'src/ground_station/ground_station/recorder_node.py': 'old_recorder_node.py',
             'src/ground_station/ground_station/recording.py': 'old_recording.py'}


# the publisher processes ----------------------------------------------------------------
def publish(drones, seconds, recorders):
    """Publisher process: wait for the ``recorders``, say ``ready``, wait for ``go``, publish."""
    import rclpy
    from rclpy.serialization import serialize_message
    from formation_core import topics
    from ground_station.bag import formation_typestore
    from ground_station.recording import default_topics
    from ground_station.rosio import message_class, to_rclpy

    rclpy.init()
    node = rclpy.create_node(f'bench_publisher_{os.getpid()}')
    store = formation_typestore()
    wanted = {getattr(topics, kind)(d): rate for d in drones for kind, rate in RATES.items()}
    publishers, payloads, stamped, every = {}, {}, {}, {}
    for spec in default_topics(drones):
        if spec.name not in wanted:
            continue
        cls = message_class(spec.msgtype)
        publishers[spec.name] = node.create_publisher(cls, spec.name, to_rclpy(spec.profile))
        payloads[spec.name] = bytearray(serialize_message(cls()))
        stamped[spec.name] = store.fielddefs[spec.msgtype][1][0][0] == 'header'
        every[spec.name] = int(round(TICK / wanted[spec.name]))
    deadline = time.monotonic() + 300  # a profiled recorder starts slowly
    while not all(p.get_subscription_count() >= recorders for p in publishers.values()):
        if time.monotonic() > deadline:
            raise SystemExit('publisher: the recorders did not subscribe within 300 s')
        time.sleep(0.1)
    print('ready', flush=True)
    sys.stdin.readline()
    names = list(publishers)
    sent = dict.fromkeys(names, 0)
    began = time.monotonic()
    tick = 0
    pack = struct.Struct('<iI').pack_into
    while time.monotonic() - began < seconds:
        for name in names:
            if tick % every[name] == 0:
                data = payloads[name]
                if stamped[name]:  # header.stamp: the first 8 bytes after the CDR header
                    now = time.time_ns()
                    pack(data, 4, now // 1_000_000_000, now % 1_000_000_000)
                publishers[name].publish(bytes(data))
                sent[name] += 1
        tick += 1
        pause = began + tick / TICK - time.monotonic()
        if pause > 0:
            time.sleep(pause)
    elapsed = time.monotonic() - began
    print(json.dumps({'sent': sent, 'elapsed': elapsed}), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


# measuring the recorder ----------------------------------------------------------------
def thread_cpu(pid):
    """CPU seconds of each thread of ``pid``: {(tid, name): seconds}."""
    out = {}
    tick = os.sysconf('SC_CLK_TCK')
    for tid in os.listdir(f'/proc/{pid}/task'):
        try:
            with open(f'/proc/{pid}/task/{tid}/stat') as stream:
                text = stream.read()
        except OSError:
            continue
        name = text[text.index('(') + 1:text.rindex(')')]
        fields = text.rsplit(')', 1)[1].split()
        out[(int(tid), name)] = (int(fields[11]) + int(fields[12])) / tick
    return out


def split_cpu(pid, before, after):
    """(total, Python main thread, other threads) CPU seconds between two samples."""
    total = main = 0.0
    for key, seconds in after.items():
        used = seconds - before.get(key, 0.0)
        total += used
        if key[0] == pid:
            main += used
    return total, main, total - main


def burstiness(stamps, window=0.1):
    """Share of the lost 50 Hz messages that fall in the worst 5 % of ``window``-s windows.

    A message is lost where two consecutive stamps of a topic are more than 1.5 periods apart
    (the missing ones spread over the gap). About 0.05-0.1 means losses spread evenly (a recorder
    short of CPU all along); near 1, they come in bursts (the middleware's threads stalled).
    """
    lost = []
    for times in stamps.values():
        times = np.sort(np.asarray(times))
        gaps = np.diff(times)
        for begin, gap in zip(times[:-1][gaps > 1.5 / TICK], gaps[gaps > 1.5 / TICK]):
            missing = int(round(gap * TICK)) - 1
            lost += list(begin + np.arange(1, missing + 1) / TICK)
    if not lost:
        return float('nan')
    lost = np.asarray(lost)
    edges = np.arange(lost.min(), lost.max() + window, window)
    counts = np.sort(np.histogram(lost, bins=max(1, len(edges) - 1))[0])[::-1]
    span = max(max(t) for t in stamps.values()) - min(min(t) for t in stamps.values())
    worst = max(1, int(round(0.05 * span / window)))
    return float(counts[:worst].sum() / len(lost))


def kind_of(name):
    for kind in RATES:
        if name.endswith({'uwb_pose': '/uwb/pose', 'ground_truth': '/ground_truth/odom',
                          'setpoint_accel': '/setpoint/accel', 'tracking': '/tracking',
                          'mavlink_odom': '/mavlink/odom',
                          'mavlink_state': '/mavlink/state'}[kind]):
            return kind
    return None


def old_recorder(ref):
    """The recorder node file of git ``ref`` (with its bag writer), under build/bench_baseline.

    Run with the current packages otherwise; returns the node file's path.
    """
    commit = subprocess.run(['git', '-C', TOP, 'rev-parse', '--short=12', ref], check=True,
                            capture_output=True, text=True).stdout.strip()
    root = os.path.join(TOP, 'build', 'bench_baseline', commit, 'recorder_old')
    os.makedirs(root, exist_ok=True)
    for source, target in OLD_FILES.items():
        text = subprocess.run(['git', '-C', TOP, 'show', f'{commit}:{source}'], check=True,
                              capture_output=True, text=True).stdout
        text = text.replace('from ground_station.recording import', 'from old_recording import')
        with open(os.path.join(root, target), 'w', encoding='utf-8') as stream:
            stream.write(text)
    return os.path.join(root, 'old_recorder_node.py')


def parse_config(config):
    """``WHO[:NAME=VALUE,...]`` as (who, {name: value}); who is ``old`` or ``new``."""
    who, _, rest = config.partition(':')
    if who not in ('old', 'new'):
        raise SystemExit(f'recorder_throughput: bad config {config!r}: expected old or new, '
                         'then :NAME=VALUE,...')
    parameters = dict(item.split('=', 1) for item in rest.split(',') if item)
    return who, parameters


def recorder_args(output, names, config, label, ref):
    from formation_testing.processes import executable
    who, parameters = parse_config(config)
    command = [executable('ground_station', 'recorder')] if who == 'new' else \
        [sys.executable, old_recorder(ref)]
    args = command + ['--ros-args', '-r', f'__node:=recorder_{label}', '-p',
                      f'output:={output}', '-p', f'drones:=[{", ".join(names)}]']
    for name, value in parameters.items():
        if not name.startswith('env.'):
            args += ['-p', f'{name}:={value}']
    return args


def drain_figures(log):
    """(period, p95, max) ms of the drains from a recorder's closing log line, or None."""
    match = re.search(r'drained every ([0-9.]+) ms: p95 ([0-9.]+) ms, max ([0-9.]+) ms', log)
    return tuple(float(g) for g in match.groups()) if match else None


def measure(output, sent, elapsed, cpu, wall, log):
    from ground_station.bag import open_bag
    total, main, middleware = cpu
    with open_bag(output) as bag:
        complete = bag.complete and os.path.exists(os.path.join(output, 'metadata.yaml'))
        counts = {name: bag.topics[name].count for name in sent if name in bag.topics}
        lags, stamps, order = [], {}, True
        fast = [n for n in sent if RATES[kind_of(n)] == 50]
        for topic, received, data in bag.messages(fast):
            sec, nsec = struct.unpack_from('<iI', data, 4)
            stamp = sec * 1_000_000_000 + nsec
            lags.append(received - stamp)
            times = stamps.setdefault(topic, [])
            order = order and (not times or times[-1] < stamp * 1e-9)
            times.append(stamp * 1e-9)
    by_kind = {}
    for name, count in sent.items():
        kind = kind_of(name)
        got, offered = by_kind.get(kind, (0, 0))
        by_kind[kind] = (got + counts.get(name, 0), offered + count)
    recorded, offered = sum(counts.values()), sum(sent.values())
    lags = np.array(lags) * 1e-6
    return {
        'offered_rate': offered / elapsed, 'recorded': recorded / offered,
        'by_kind': {k: got / max(n, 1) for k, (got, n) in by_kind.items()},
        'complete': complete, 'in_order': order, 'cpu': total / wall, 'cpu_main': main / wall,
        'cpu_middleware': middleware / wall, 'us_per_message': 1e6 * total / max(recorded, 1),
        'latency': (np.percentile(lags, 50), np.percentile(lags, 95), lags.max())
        if len(lags) else (np.nan,) * 3,
        'elapsed': elapsed, 'bursts': burstiness(stamps), 'drain': drain_figures(log),
    }


def run_case(drones, configs, seconds, publishers, ref, profile=None):
    """Record ``drones`` drones with every recorder of ``configs`` at once: {config: figures}."""
    from formation_testing.processes import ProcessGroup
    names = [f'drone_{i}' for i in range(drones)]
    directory = tempfile.mkdtemp(prefix='bench_recorder_')
    group = ProcessGroup()
    try:
        recorders = {}
        for i, config in enumerate(configs):
            output = os.path.join(directory, f'bag{i}')
            args = recorder_args(output, names, config, i, ref)
            if profile and shutil.which('py-spy'):  # sampling: the native frames too
                args = ['py-spy', 'record', '--native', '--format', 'raw', '--rate', '200',
                        '--output', profile, '--'] + args
            elif profile:
                args = [sys.executable, '-m', 'cProfile', '-o', profile] + args
            log = os.path.join(directory, f'recorder{i}.log')
            env = {k[4:]: v for k, v in parse_config(config)[1].items() if k.startswith('env.')}
            recorders[config] = (group.start(args, log=log, env=env), output, log)
        shares = [names[i::publishers] for i in range(publishers)]
        children = [subprocess.Popen([sys.executable, __file__, '--publish', str(seconds),
                                      str(len(configs)), *share], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True)
                    for share in shares if share]
        for child in children:
            if child.stdout.readline().strip() != 'ready':
                raise SystemExit('recorder_throughput: a publisher failed to start')
        time.sleep(0.5)
        cpu0 = {c: thread_cpu(r[0].pid) for c, r in recorders.items()}
        wall0 = time.monotonic()
        for child in children:
            child.stdin.write('go\n')
            child.stdin.flush()
        results = [json.loads(child.stdout.readline()) for child in children]
        for child in children:
            child.wait(timeout=60)
        time.sleep(1.0)  # the last samples in flight
        cpu1 = {c: thread_cpu(r[0].pid) for c, r in recorders.items()}
        wall = time.monotonic() - wall0
        for recorder, _, _ in recorders.values():
            os.killpg(recorder.pid, signal.SIGINT)
        for recorder, _, _ in recorders.values():
            recorder.wait(timeout=120)
        elapsed = max(r['elapsed'] for r in results)
        sent = {}
        for r in results:
            sent.update(r['sent'])
        figures = {}
        for config, (recorder, output, log) in recorders.items():
            with open(log, encoding='utf-8', errors='replace') as stream:
                text = stream.read()
            cpu = split_cpu(recorder.pid, cpu0[config], cpu1[config])
            figures[config] = measure(output, sent, elapsed, cpu, wall, text)
        return figures
    finally:
        group.stop_all()
        shutil.rmtree(directory, ignore_errors=True)


def print_spy(path, top=25):
    """The share of py-spy's samples (raw format) of the busiest thread in each function:
    itself (the leaf frame), and with what it calls (any frame)."""
    threads = {}
    with open(path, encoding='utf-8') as stream:
        for line in stream:
            stack, _, count = line.rstrip().rpartition(' ')
            frames = stack.split(';')
            threads.setdefault(frames[0], []).append((frames[1:], int(count)))
    thread, samples = max(threads.items(), key=lambda t: sum(c for _, c in t[1]))
    print(f'{sum(c for _, c in samples)} samples of the busiest thread; while spinning:')
    samples = [(f, c) for f, c in samples if any('spin_until_stopped' in x for x in f)]
    total = sum(c for _, c in samples)
    own, within = {}, {}
    for frames, count in samples:
        if frames:
            own[frames[-1]] = own.get(frames[-1], 0) + count
        for frame in set(frames):
            within[frame] = within.get(frame, 0) + count
    print(f'{total} samples')
    for title, table in (('self', own), ('inclusive', within)):
        print(f'  by {title}:')
        for frame, count in sorted(table.items(), key=lambda f: -f[1])[:top]:
            print(f'    {count / total:6.1%}  {frame[:150]}')


def bench_writer(count):
    from mcap.writer import CompressionType, Writer as McapLibraryWriter
    from nav_msgs.msg import Odometry
    from rclpy.serialization import serialize_message
    from ground_station.bag import formation_typestore
    from ground_station.recording import BagWriter, QOS_PROFILES
    msg = Odometry(child_frame_id='drone_0/base_link')
    msg.header.frame_id = 'world'
    msg.pose.pose.position.x = 1.0
    msg.pose.pose.orientation.w = 1.0
    payload = serialize_message(msg)
    store = formation_typestore()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for storage in ('mcap', 'sqlite3'):
            began = time.perf_counter()
            writer = BagWriter(os.path.join(tmp, storage), store, storage)
            writer.add_topic('/drone_0/ground_truth/odom', 'nav_msgs/msg/Odometry',
                             QOS_PROFILES['sensor'])
            for i in range(count):
                writer.write('/drone_0/ground_truth/odom', i * 20_000_000, payload)
                if i % 1000 == 999:
                    writer.flush()
            writer.close()
            results[storage] = count / (time.perf_counter() - began)
        began = time.perf_counter()  # the drain's way: batches of 5 (a 50 Hz topic at 10 Hz)
        writer = BagWriter(os.path.join(tmp, 'batched'), store, 'mcap')
        writer.add_topic('/drone_0/ground_truth/odom', 'nav_msgs/msg/Odometry',
                         QOS_PROFILES['sensor'])
        for i in range(0, count, 5):
            writer.write_many('/drone_0/ground_truth/odom',
                              [(payload, (i + k) * 20_000_000) for k in range(5)])
            if i % 1000 == 995:
                writer.flush()
        writer.close()
        results['mcap, write_many of 5'] = count / (time.perf_counter() - began)
        began = time.perf_counter()
        with open(os.path.join(tmp, 'peer.mcap'), 'wb') as stream:
            peer = McapLibraryWriter(stream, compression=CompressionType.NONE)
            peer.start('ros2', 'bench')
            msgdef, _ = store.generate_msgdef('nav_msgs/msg/Odometry', ros_version=2)
            schema = peer.register_schema('nav_msgs/msg/Odometry', 'ros2msg', msgdef.encode())
            channel = peer.register_channel('/drone_0/ground_truth/odom', 'cdr', schema)
            for i in range(count):
                peer.add_message(channel, i * 20_000_000, payload, i * 20_000_000)
            peer.finish()
        results['mcap library (peer)'] = count / (time.perf_counter() - began)
    print(f'writer, {count} Odometry messages ({len(payload)} bytes):')
    peer = results['mcap library (peer)']
    for name, rate in results.items():
        print(f'  {name:22s} {rate:10.0f} msg/s   ({rate / peer:.2f} x peer)')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0)
    parser.add_argument('--drones', type=int, nargs='+', default=[6, 50, 100])
    parser.add_argument('--configs', nargs='+', default=['old', 'new'],
                        help='recorders to compare, recording at once: old (--baseline) or '
                             'new, each optionally :NAME=VALUE,... (recorder parameters)')
    parser.add_argument('--baseline', default=BASELINE, help='git ref of the old recorder')
    parser.add_argument('--publishers', type=int, default=2)
    parser.add_argument('--writes', type=int, default=50_000)
    parser.add_argument('--profile', action='store_true')
    parser.add_argument('--publish', nargs='+', help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.publish:
        publish(args.publish[2:], float(args.publish[0]), int(args.publish[1]))
        return 0
    for config in args.configs:
        parse_config(config)
    from formation_testing.isolation import isolate
    isolate()  # a private ROS domain on localhost, as the tests get
    if args.writes:
        bench_writer(args.writes)
    print(f'recorder, {args.seconds:g} s per run, {args.publishers} publisher processes, '
          f'{len(args.configs)} recorders at once (old = {args.baseline}); latency = stamp to '
          'DDS reception (bag time), 50 Hz topics; write = drain period + p95 / max drain')
    print(f'{"drones":>6s} {"config":>24s} {"offered":>9s} {"recorded":>8s} {"complete":>8s} '
          f'{"p50 ms":>7s} {"p95 ms":>7s} {"max ms":>7s} {"write ms":>11s} {"CPU":>6s} '
          f'{"python":>6s} {"DDS":>6s} {"us/msg":>6s} {"bursts":>6s}  worst kind')
    for drones in args.drones:
        load = os.getloadavg()
        figures = run_case(drones, args.configs, args.seconds, args.publishers, args.baseline)
        for config, r in figures.items():
            worst = min(r['by_kind'].items(), key=lambda item: item[1])
            drain = r['drain']
            write = f'{drain[0] + drain[1]:.0f} / {drain[0] + drain[2]:.0f}' if drain else '-'
            print(f'{drones:6d} {config:>24s} {r["offered_rate"]:7.0f}/s {r["recorded"]:8.2%} '
                  f'{"yes" if r["complete"] else "NO":>8s} {r["latency"][0]:7.2f} '
                  f'{r["latency"][1]:7.2f} {r["latency"][2]:7.1f} {write:>11s} '
                  f'{r["cpu"]:6.1%} {r["cpu_main"]:6.1%} {r["cpu_middleware"]:6.1%} '
                  f'{r["us_per_message"]:6.1f} {r["bursts"]:6.2f}  {worst[0]} {worst[1]:.2%}'
                  f'{"" if r["in_order"] else "  OUT OF ORDER"}', flush=True)
        old, new = (next((figures[c] for c in args.configs if c == who), None)
                    for who in ('old', 'new'))
        if old and new:
            print(f'{drones:6d} {"new / old CPU":>24s} {new["cpu"] / old["cpu"]:.2f} x   '
                  f'(load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f})', flush=True)
        else:
            print(f'{drones:6d} load average {load[0]:.1f} {load[1]:.1f} {load[2]:.1f}')
    if args.profile:
        drones, config = max(args.drones), args.configs[-1]
        with tempfile.TemporaryDirectory() as tmp:
            path = os.path.join(tmp, 'recorder.prof')
            r = run_case(drones, [config], args.seconds, args.publishers, args.baseline,
                         profile=path)[config]
            print(f'profile of the recorder ({drones} drones, {config}; recorded '
                  f'{r["recorded"]:.2%}, CPU {r["cpu"]:.1%} under cProfile):')
            if shutil.which('py-spy'):
                print_spy(path)
            else:
                pstats.Stats(path).sort_stats('tottime').print_stats(25)
    return 0


if __name__ == '__main__':
    sys.exit(main())
