"""Finalise a bag whose recording process died before ``close()``.

``recover(bag_dir)`` reads what the cut MCAP holds (every complete chunk,
see ``BagReader``), writes it again as a finalised MCAP (summary, footer)
with the same topics, schemas, QoS, type hashes, metadata records and
attachments, and writes ``metadata.yaml``. The cut original is kept next to
it as ``<name>_0.mcap.truncated`` unless ``keep_original=False``.
"""
from __future__ import annotations

import os
import shutil
from pathlib import Path

from .errors import BagError
from .reader import BagReader
from .writer import ROSBAG2_METADATA_NAME, BagWriter


def needs_recovery(bag_dir) -> bool:
    """True if the bag has no metadata.yaml or its MCAP is not finalised."""
    path = Path(bag_dir)
    if not (path / "metadata.yaml").is_file():
        return True
    with BagReader(path) as r:
        return r.truncated


def recover(bag_dir, *, keep_original: bool = True) -> dict:
    """Rewrite a cut bag as a finalised one; returns {topic: message count}.

    A bag that is already complete is left alone (returns its counts).
    """
    path = Path(bag_dir)
    r = BagReader(path)
    try:
        counts = {name: t.count for name, t in r.topics.items()}
        if not r.truncated and (path / "metadata.yaml").is_file():
            return counts
        if r.path.is_file():
            raise BagError(f"{str(path)!r} is a file; recover() works on a bag directory")
        for name, t in r.topics.items():
            if not t.type:
                raise BagError(f"topic {name!r} has no schema in {str(r.mcap_path)!r}; cannot rewrite it")
        work = path.parent / f".{path.name}.recover-{os.getpid()}"
        if work.exists():
            shutil.rmtree(work)
        work.mkdir()
        custom = (r.bag_metadata or {}).get("custom_data") or None
        w = BagWriter(work / path.name, custom_data=custom, _mcap_name=r.mcap_path.name)
        try:
            for name, t in r.topics.items():
                w.add_topic(name, t.type, t.qos, schema_text=r.schemas.get(t.type),
                            topic_type_hash=t.type_hash)
            for name, meta in r.metadata.items():
                if name != ROSBAG2_METADATA_NAME:
                    w.add_metadata(name, meta)
            for a in r.attachments:
                w.add_attachment(a.name, a.data, a.media_type, a.log_time_ns, a.create_time_ns)
            for topic, log, pub, seq, data in r.records():
                w.write(topic, data, log, pub, seq)
        finally:
            w.close()
    finally:
        r.close()
    new_mcap = work / path.name / r.mcap_path.name
    if keep_original:
        os.replace(r.mcap_path, r.mcap_path.with_name(r.mcap_path.name + ".truncated"))
    os.replace(new_mcap, path / r.mcap_path.name)
    os.replace(work / path.name / "metadata.yaml", path / "metadata.yaml")
    shutil.rmtree(work, ignore_errors=True)
    return counts
