"""The tables of a nuScenes-layout fixture (dt-make-nuscenes) read as the devkit reads them,
for the tests that check the C++ reader and the Python package against them."""
import json
import os


def table(root, name):
    return json.load(open(os.path.join(root, "v1.0-synth", name + ".json")))


def key_frames(root):
    """sample token -> {channel: sample_data record}, from the tables as the devkit reads them."""
    sensors = {s["token"]: s["channel"] for s in table(root, "sensor")}
    calib = {c["token"]: sensors[c["sensor_token"]] for c in table(root, "calibrated_sensor")}
    out = {}
    for sd in table(root, "sample_data"):
        if sd["is_key_frame"]:
            out.setdefault(sd["sample_token"], {})[calib[sd["calibrated_sensor_token"]]] = sd
    return out
