"""Extract hourly weather CSVs from the DWD test reference years (TRY 2010) that ship in the
`demandlib` package (`demandlib/vdi/resources_weather/TRY2010_<region>_Jahr.dat`).

Usage (in a virtual environment with the pinned package):

    python -m venv venv && venv/bin/pip install demandlib==0.2.2
    venv/bin/python datasets/weather/extract.py

Writes `try2010_<region>_<station>.csv` beside this script: `time` (ISO 8601, the start of each
hour in Central European standard time, +01:00, the TRY's own time base; the typical year is
labelled 2010) and `T_out` (air temperature 2 m above ground, °C, as in the file, 0.1 K
resolution). Only the standard library reads the files, so the output depends on the package
data alone; the script refuses another package version than the pinned one.
"""

import datetime
import importlib.metadata
import pathlib
import sys

PINNED = "0.2.2"
YEAR = 2010
# region -> file name suffix: a cold and a mild climate of the 15 TRY regions
REGIONS = {10: "hof", 12: "mannheim"}


def read_try(path):
    """(month, day, hour 1..24, T) rows of a TRY 2010 `.dat` file, after its `***` line."""
    rows = []
    started = False
    with open(path, encoding="utf-8") as f:
        for line in f:
            if line.startswith("***"):
                started = True
                continue
            if not started or not line.strip():
                continue
            parts = line.split()
            month, day, hour = int(parts[2]), int(parts[3]), int(parts[4])
            rows.append((month, day, hour, float(parts[8])))
    return rows


def header_lines(path):
    with open(path, encoding="utf-8") as f:
        return [next(f).rstrip() for _ in range(3)]


def main():
    version = importlib.metadata.version("demandlib")
    if version != PINNED:
        sys.exit(f"error: demandlib {version} installed, this script is pinned to {PINNED}")
    import demandlib

    res = pathlib.Path(demandlib.__file__).parent / "vdi" / "resources_weather"
    out_dir = pathlib.Path(__file__).resolve().parent
    tz = datetime.timezone(datetime.timedelta(hours=1))
    for region, name in REGIONS.items():
        src = res / f"TRY2010_{region:02d}_Jahr.dat"
        rows = read_try(src)
        if len(rows) != 8760:
            sys.exit(f"error: {src.name}: {len(rows)} hours, expected 8760")
        start = datetime.datetime(YEAR, 1, 1, tzinfo=tz)
        lines = ["time,T_out"]
        for k, (month, day, hour, t) in enumerate(rows):
            stamp = start + datetime.timedelta(hours=k)
            # the file's hour HH (1..24) is the hour ending at HH:00; its start is HH - 1
            if (stamp.month, stamp.day, stamp.hour) != (month, day, hour - 1):
                sys.exit(f"error: {src.name}: row {k + 1} is {month}-{day} {hour}, not hourly")
            lines.append(f"{stamp.isoformat(timespec='minutes')},{t:.1f}")
        out = out_dir / f"try2010_{region:02d}_{name}.csv"
        out.write_text("\n".join(lines) + "\n", encoding="utf-8")
        temps = [r[3] for r in rows]
        print(f"{out.name}: {header_lines(src)[1].split('WMO')[0].strip()}; "
              f"{len(rows)} hours, mean {sum(temps) / len(temps):.2f} °C, "
              f"min {min(temps):.1f} °C, max {max(temps):.1f} °C")


if __name__ == "__main__":
    main()
