"""The initiator: one tentative track per unassigned detection, ids in order."""

from mp_msgs_py.domain import Detection
from mp_tracker.initiator import Initiator
from mp_tracker.track import TrackModel

MODEL = TrackModel(0.05, 0.3, 1.0, 5)


def test_one_tentative_track_per_detection_with_increasing_ids():
    init = Initiator(MODEL, first_id=7)
    dets = [Detection(1.0, 0, 2.0, 3.0, (0.0025, 0, 0, 0.0025)),
            Detection(1.0, 0, 4.0, 3.0, (0.0025, 0, 0, 0.0025))]
    tracks = init.initiate(dets)
    assert [t.track_id for t in tracks] == [7, 8]
    assert [t.detections for t in tracks] == [[dets[0]], [dets[1]]]
    assert all(t.event_count() == 0 for t in tracks)
    assert [t.track_id for t in init.initiate(dets[:1])] == [9]  # never reused
    # A single detection predicts where it was, with the speed limit's spread after.
    mean, var = tracks[0].predict(3.0)
    assert tuple(mean) == (2.0, 3.0)
    assert var == 0.0025 + MODEL.sigma_v ** 2 * 4.0
