"""A campaign on disk: manifest.json (parameters, code version, chunk plan) and one Parquet file per chunk.

Layout of DIR:
  manifest.json              {"format", "kind", "params", "code", "chunks": [[index, runs], ...], "created_utc"}
  chunks/chunk-000123.parquet  the per-run columns of chunk 123, written when it completes (write to a temporary
                             name, then rename: a file that exists is whole)
  results.json               the report of the finished campaign
Any Parquet reader opens the chunk files (``pyarrow.parquet.read_table(DIR + "/chunks")``, pandas, polars, DuckDB).
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import time
from pathlib import Path

import numpy as np

from idlemon.errors import ConfigError

FORMAT = 1
# the code whose change changes results: the whole monitor (its core and calibration), the plant and scenario
# modules, and the campaign's kernel, rows and tasks (not its report, plots or engine: a report is recomputed)
_SIM_SOURCES = ("plant.py", "params.py", "scenarios.py", "bench_fdi.py", "fdi_eval.py", "fdi_model.py",
                "fdi_lda.py", "fdi_estimator.py", "eval_lda.py", "lda_train.py", "campaign/kernel.py",
                "campaign/rows.py", "campaign/tasks.py")  # fmt: skip


def _source_files() -> list[tuple[str, Path]]:
    import idlemon.firmware
    import idlemon.simbench

    fw = Path(idlemon.firmware.__file__).parent
    sim = Path(idlemon.simbench.__file__).parent
    files = [(f"firmware/{p.relative_to(fw)}", p) for p in sorted(fw.rglob("*")) if p.suffix in (".py", ".json")
             and "__pycache__" not in p.parts]  # fmt: skip
    files += [(f"simbench/{rel}", sim / rel) for rel in _SIM_SOURCES if (sim / rel).exists()]
    return files


def code_version() -> dict:
    """idlemon's version, the git commit when known, and a digest of the result-defining sources."""
    from idlemon import __version__

    h = hashlib.sha256()
    for rel, p in _source_files():
        h.update(rel.encode() + b"\0" + p.read_bytes())
    out = {"idlemon": __version__, "sources_sha256": h.hexdigest()}
    root = Path(__file__).resolve().parents[2]
    try:
        out["git"] = subprocess.run(["git", "-C", str(root), "rev-parse", "HEAD"], capture_output=True, text=True,
                                    timeout=5, check=True).stdout.strip()  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        out["git"] = None
    return out


class Store:
    def __init__(self, out: str | Path):
        self.dir = Path(out)
        self.chunk_dir = self.dir / "chunks"

    @property
    def manifest_path(self) -> Path:
        return self.dir / "manifest.json"

    def read_manifest(self) -> dict | None:
        try:
            return json.loads(self.manifest_path.read_text())
        except FileNotFoundError:
            return None
        except (OSError, json.JSONDecodeError) as exc:
            raise ConfigError("out", f"{self.manifest_path} is unreadable: {exc}") from None

    def open(self, params: dict, chunks: list[tuple[int, int]], resume: bool) -> dict:
        """Create the campaign directory, or check that the stored one is this campaign. Returns the manifest.
        A stored campaign with other parameters or other code is an error; one with missing chunks needs
        --resume (a finished one is simply read back)."""
        man = self.read_manifest()
        code = code_version()
        if man is None:
            if self.chunk_dir.exists() and any(self.chunk_dir.iterdir()):
                raise ConfigError("out", f"{self.dir} holds chunks but no manifest.json")
            self.chunk_dir.mkdir(parents=True, exist_ok=True)
            man = {"format": FORMAT, "kind": params["kind"], "params": params, "code": code,
                   "chunks": [list(c) for c in chunks], "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ",
                                                                                     time.gmtime())}  # fmt: skip
            _atomic_write(self.manifest_path, json.dumps(man, indent=1).encode())
            return man
        if man.get("format") != FORMAT:
            raise ConfigError("out", f"{self.manifest_path}: format {man.get('format')}, expected {FORMAT}")
        stored = man["params"]
        for key in sorted(set(stored) | set(params)):
            if stored.get(key) != params.get(key):
                raise ConfigError(key.replace("_", "-"), f"differs from the campaign stored in {self.dir} "
                                  f"({stored.get(key)!r} there, {params.get(key)!r} now)")  # fmt: skip
        if self.missing(chunks) and man["code"]["sources_sha256"] != code["sources_sha256"]:
            # a finished campaign is read back whatever the code now; an unfinished one is not completed by
            # other code (its chunks would not be one campaign's)
            raise ConfigError("out", f"the campaign in {self.dir} was started by other code "
                              f"(idlemon {man['code']['idlemon']}, git {man['code'].get('git')}); "
                              "use a new --out")  # fmt: skip
        if self.missing(chunks) and self.done(chunks) and not resume:
            raise ConfigError("resume", f"{self.dir} holds an unfinished campaign: add --resume to continue it")
        self.chunk_dir.mkdir(parents=True, exist_ok=True)
        return man

    def path(self, chunk: int) -> Path:
        return self.chunk_dir / f"chunk-{chunk:06d}.parquet"

    def has(self, chunk: int) -> bool:
        return self.path(chunk).exists()

    def missing(self, chunks) -> list[tuple[int, int]]:
        return [c for c in chunks if not self.has(c[0])]

    def done(self, chunks) -> list[tuple[int, int]]:
        return [c for c in chunks if self.has(c[0])]

    def write(self, chunk: int, cols: dict[str, np.ndarray]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        tmp = self.path(chunk).with_suffix(".parquet.tmp")
        pq.write_table(pa.table({k: np.asarray(v) for k, v in cols.items()}), tmp)
        os.replace(tmp, self.path(chunk))

    def read(self, chunks) -> dict[str, np.ndarray]:
        """The stored columns of the given chunks, concatenated in chunk order."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        tables = [pq.read_table(self.path(c)) for c, _ in sorted(chunks)]
        t = pa.concat_tables(tables)
        return {name: t.column(name).to_numpy() for name in t.column_names}

    def write_results(self, doc: dict) -> None:
        _atomic_write(self.dir / "results.json", json.dumps(doc, indent=1, default=_jsonable).encode())


def _atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def _jsonable(o):
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)
