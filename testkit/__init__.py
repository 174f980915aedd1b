"""The test wing's doubles and harnesses, shared by the tests and benchmarks of every part;
production code never imports it (``.importlinter``).

- :mod:`testkit.fake_plc`: a fake PLC speaking the mailbox protocol, with faults on cue.
- :mod:`testkit.ports`: free loopback ports for the servers of tests and benchmarks.
- :mod:`testkit.links`: link doubles (an RTU pseudo-terminal pair, a delaying TCP proxy).
- :mod:`testkit.appdriver`: the PLC application on the soft PLC in this process, driven as the
  gateway and the machine do (the ST suites of ``plc/tests``, ``bench/bench_plc_app.py``).
- :mod:`testkit.softplc`: the real soft PLC on the real application in a child process
  (``python -m testkit.softplc``).
"""
