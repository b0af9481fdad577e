"""(maintainers) Refresh the manifest's content fingerprints from bit-identical local builds.

Fingerprints recorded before 2026-12-22 hold [sum |x|, sum x^2] per float key, which cannot see a flipped sign or
reordered values; `eor_envs.fingerprint` now adds a signed and a position-weighted sum. For each id given (default:
every id built under the dataset root), the manifest build that the local build equals byte for byte gets the
current fingerprint (`eor_envs.data.manifest.refresh_content`); ids without a built, bit-identical copy are listed.

    .venv/bin/python scripts/refresh_manifest_content.py [ID ...]   (MINARI_DATASETS_PATH picks the root)
"""

from __future__ import annotations

import sys

from eor_envs.data.ids import DATASET_IDS, dataset_path
from eor_envs.data.manifest import refresh_content


def main(ids: list[str]) -> int:
    for dataset_id in ids or [i for i in DATASET_IDS if (dataset_path(i) / "data").is_dir()]:
        try:
            print(f"{dataset_id}: refreshed {refresh_content(dataset_id)}")
        except (ValueError, FileNotFoundError) as err:
            print(f"{dataset_id}: not refreshed: {err}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
