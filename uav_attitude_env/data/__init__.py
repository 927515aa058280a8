"""Expert-data generation and loading.

* :mod:`~uav_attitude_env.data.native` – per-agent ``.npz`` episodes, atomic writes, loader.
* :mod:`~uav_attitude_env.data.generate` – parallel (and batched) generation.
* :mod:`~uav_attitude_env.data.minari_export` – Minari datasets via the centralised env.
"""

from __future__ import annotations

from uav_attitude_env.data.native import NativeDataset, NativeEpisode, load_dataset

__all__ = ["NativeDataset", "NativeEpisode", "load_dataset", "generate_native", "export_minari"]


def __getattr__(name: str):
    if name == "generate_native":
        from uav_attitude_env.data.generate import generate_native

        return generate_native
    if name == "export_minari":
        from uav_attitude_env.data.minari_export import export_minari

        return export_minari
    raise AttributeError(name)
