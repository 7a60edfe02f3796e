"""The progress observer in a log (gsfmu.master.observers.Progress with tty False), on a
clock the test turns: a line every ``every`` seconds of wall time with the simulated time,
the real-time factor so far and the wall time left at that rate, beside the segment lines."""
import io

from gsfmu.master.observers import Progress, duration_text


class _Ex:
    t = 0.0


class _Clock:
    now = 100.0

    def __call__(self):
        return self.now


def test_a_log_gets_a_line_with_rate_and_time_left_every_10_s_of_wall_time():
    log, clock = io.StringIO(), _Clock()
    p = Progress(200.0, stream=log, marks=[40.0], tty=False, every=10.0, clock=clock)
    p.start(_Ex())
    for wall, t in ((5.0, 10.0), (9.99, 19.0), (10.0, 20.0), (15.0, 30.0), (20.0, 40.0), (21.0, 41.0),
                    (30.0, 50.0), (45.0, 49.0), (46.0, 60.0)):
        clock.now = 100.0 + wall
        p.sample(_Ex(), t)
    p.finish(_Ex())
    assert log.getvalue().splitlines() == [
        "t = 20.00 s of 200 s (10 %), 2x real time, about 90 s left",            # 180 s to go at 2x
        "t = 40.00 s of 200 s (20 %)",                                            # the segment switch
        "t = 40.00 s of 200 s (20 %), 2x real time, about 80 s left",
        "t = 50.00 s of 200 s (25 %), 1.67x real time, about 90 s left",         # 49 s next: taken back
        "t = 60.00 s of 200 s (30 %), 1.3x real time, about 1 min 47 s left",
        "t = 60.00 s of 200 s (30 %), stopped"]


def test_no_simulated_time_yet_and_durations_read_as_people_say_them():
    log, clock = io.StringIO(), _Clock()
    p = Progress(10.0, stream=log, tty=False, clock=clock)
    p.start(_Ex())
    clock.now += 12.0
    p.sample(_Ex(), 0.0)
    assert log.getvalue() == "t = 0.00 s of 10 s (0 %), no simulated time gained yet\n"
    assert [duration_text(s) for s in (0.4, 99.4, 119.6, 3599.0, 7199.0, 12000.0)] == [
        "0 s", "99 s", "2 min 0 s", "59 min 59 s", "1 h 59 min", "3 h 20 min"]
