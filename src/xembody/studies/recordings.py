"""The recordings cache: each dataset a study records, recorded once for every arm and study.

Recordings go to a cache shared by every arm and every study (``runs/studies/_data``), one
folder per recording spec (its hash in the name), complete once ``recording.json`` is in it.

:func:`recording_folder` is the folder of one recording spec, :func:`record` records into it
unless the recording is there already.
"""

from __future__ import annotations

import time
from pathlib import Path

from xembody.atomic import write_json_atomic
from xembody.config import to_dict
from xembody.studies.parts import Recording
from xembody.studies.run_folder import StudyLog, clock, fingerprint, now, read_json

RECORDING_FILE = "recording.json"


def recording_folder(data_dir: Path, r: Recording) -> Path:
    """The cache folder of one recording spec (its name aside: two studies calling the same
    recording differently share it)."""
    from xembody.sim.navigation.record import RECORDING_FORMAT
    from xembody.sim.navigation.scenes import WORLD_VERSION

    spec = {k: v for k, v in to_dict(r).items() if k != "name"}
    key = fingerprint({"recording": spec, "world": WORLD_VERSION, "format": RECORDING_FORMAT})
    return data_dir / f"sim_{r.embodiment}_{r.task}-{key}"


def record(r: Recording, data_dir: Path, workers: int, log: StudyLog,
           progress: bool) -> Path:
    """The dataset folder of ``r``, recorded into the cache unless it is there already."""
    folder = recording_folder(data_dir, r)
    done = read_json(folder / RECORDING_FILE)
    if done is not None:
        return folder / done["path"]
    log(f"recording {r.name}: {r.episodes} episodes of {r.embodiment} {r.task} at "
        f"{r.image_size} px into {folder}")
    t0 = time.perf_counter()
    size = (r.image_size, r.image_size)
    common = {"workers": workers, "seed_start": r.seed_start, "image_size": size,
              "randomize": r.randomize, "overwrite": True, "progress": progress}
    if r.kind == "arm":
        from xembody.sim.record import record_dataset

        path = record_dataset(r.embodiment, r.task, r.episodes, folder, **common)
    elif r.kind == "car":
        from xembody.sim.navigation.record import record_bdd100k_dataset

        path = record_bdd100k_dataset(r.episodes, folder, embodiment=r.embodiment, scene=r.task,
                                      gps_rate_hz=r.gps_rate_hz, **common)
    else:
        from xembody.sim.navigation.record import record_gnm_dataset

        path = record_gnm_dataset(r.embodiment, r.task, r.episodes, folder,
                                  excursion_rate=r.excursion_rate, redraw_rate=r.redraw_rate,
                                  runs_per_route=r.runs_per_route, **common)
    seconds = time.perf_counter() - t0
    write_json_atomic(folder / RECORDING_FILE, {"recording": to_dict(r), "path":
                                                str(Path(path).relative_to(folder)),
                                                "seconds": round(seconds, 1), "finished": now()})
    log(f"recorded {r.name} in {clock(seconds)}")
    return Path(path)
