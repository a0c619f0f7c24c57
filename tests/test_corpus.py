"""Run the bad-input corpus (tests/corpus): every case must end in its clear error or its documented repair.

Cases run in worker subprocesses (tests/corpus/cases.py), many per process to keep the cost of importing Warp
low; each case has a timeout. A worker that dies (segfault, abort) marks its current case a crash, one that
stops answering marks it a hang; a fresh worker then takes the remaining cases. WARPGRASP_SLOW=1 adds the slow
cases (the 2M-triangle mesh). `test_corpus_summary` prints the tally and fails on any crash, hang or mismatch.
"""

from __future__ import annotations

import collections
import json
import os
import queue
import subprocess
import sys
import threading
import time

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "corpus"))

import cases as corpus_cases  # noqa: E402
import make_corpus  # noqa: E402

SLOW = os.environ.get("WARPGRASP_SLOW", "") not in ("", "0")
ACTIVE = [c for c in corpus_cases.CASES if SLOW or not c.slow]
WORKERS = 2


def _reader(stream, q):
    for line in stream:
        q.put(line)
    q.put(None)


def run_cases(corpus_dir: str, cases, python: str = sys.executable) -> dict:
    """name -> result dict (see cases.run_case), with status 'crash' / 'hang' filled in by the supervisor."""
    results, todo = {}, [c.name for c in cases]
    script = os.path.join(HERE, "corpus", "cases.py")
    env = {**os.environ, "PYTHONFAULTHANDLER": "1"}
    while todo:
        proc = subprocess.Popen([python, script, corpus_dir, *todo], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                text=True, env=env, cwd=os.path.dirname(HERE))
        q: queue.Queue = queue.Queue()
        threading.Thread(target=_reader, args=(proc.stdout, q), daemon=True).start()
        err_lines: list = []
        threading.Thread(target=lambda: err_lines.extend(proc.stderr), daemon=True).start()
        current, started = None, time.monotonic()
        startup = 120.0  # importing warpgrasp (and compiling kernels the first time)
        while True:
            limit = corpus_cases.BY_NAME[current].timeout if current else startup
            try:
                line = q.get(timeout=max(0.1, limit - (time.monotonic() - started)))
            except queue.Empty:
                proc.kill()
                proc.wait()
                name = current or todo[0]
                results[name] = {"name": name, "status": "hang", "message": f"no result after {limit:.0f} s",
                                 "warnings": []}
                break
            if line is None:  # the worker exited
                proc.wait()
                if current is not None:
                    tail = "".join(err_lines[-6:]).strip()
                    results[current] = {"name": current, "status": "crash", "warnings": [],
                                        "message": f"worker died with exit status {proc.returncode}: {tail}"}
                elif proc.returncode != 0 and todo and todo[0] not in results:
                    results[todo[0]] = {"name": todo[0], "status": "crash", "warnings": [],
                                        "message": f"worker failed to start: {''.join(err_lines[-6:]).strip()}"}
                break
            if line.startswith("@@START "):
                current, started = line.split(None, 1)[1].strip(), time.monotonic()
            elif line.startswith("@@RESULT "):
                res = json.loads(line[len("@@RESULT "):])
                results[res["name"]] = res
                current, started = None, time.monotonic()
        todo = [n for n in todo if n not in results]
    return results


@pytest.fixture(scope="module")
def corpus_results(tmp_path_factory):
    d = str(tmp_path_factory.mktemp("corpus"))
    make_corpus.generate(d, slow=SLOW)
    # two workers on interleaved halves: the machine has two cores and most cases are I/O-light Python
    halves = [ACTIVE[i::WORKERS] for i in range(WORKERS)]
    out = {}
    threads = [threading.Thread(target=lambda h=h: out.update(run_cases(d, h))) for h in halves]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return out


@pytest.mark.parametrize("name", [c.name for c in ACTIVE])
def test_case(corpus_results, name):
    case = corpus_cases.BY_NAME[name]
    category, why = corpus_cases.judge(case, corpus_results[name])
    assert category in ("clear error", "repair", "ok"), f"{name}: {category}: {why}"


def test_corpus_summary(corpus_results, capsys):
    tally = collections.Counter()
    bad = []
    for case in ACTIVE:
        category, why = corpus_cases.judge(case, corpus_results[case.name])
        tally[category] += 1
        if category in ("crash", "hang", "mismatch"):
            bad.append(f"  {case.name}: {category}: {why}")
    skipped = len(corpus_cases.CASES) - len(ACTIVE)
    line = (f"corpus: {len(ACTIVE)} cases ({skipped} slow skipped), {tally['clear error']} clear errors, "
            f"{tally['repair']} repairs, {tally['ok']} ok, {tally['crash']} crashes, {tally['hang']} hangs, "
            f"{tally['mismatch']} mismatches")
    with capsys.disabled():
        print("\n" + line + ("\n" + "\n".join(bad) if bad else ""))
    assert not bad, line + "\n" + "\n".join(bad)


def test_every_case_file_is_generated(tmp_path):
    make_corpus.generate(str(tmp_path), slow=False)
    files = set(os.listdir(tmp_path))
    for case in corpus_cases.CASES:
        if isinstance(case.arg, str) and "." in case.arg and not case.arg.startswith("no_such") and not case.slow:
            assert case.arg in files, f"{case.name}: {case.arg} is not generated"
