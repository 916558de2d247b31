"""Execute a lesson and save every figure it shows as PNG, to look at them.

    .venv/bin/python tools/lesson_figures.py lessons/02_world.py /tmp/figures
"""
import base64
import sys
from pathlib import Path

import jupytext
from nbclient import NotebookClient


def main(lesson: str, out: str) -> None:
    path = Path(lesson)
    notebook = jupytext.read(path)
    NotebookClient(notebook, timeout=1200, kernel_name="python3",
                   resources={"metadata": {"path": str(path.parent)}}).execute()
    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    count = 0
    for i, cell in enumerate(notebook.cells):
        for output in cell.get("outputs", []):
            if "image/png" in output.get("data", {}):
                count += 1
                (folder / f"{path.stem}_{count:02d}_cell{i}.png").write_bytes(base64.b64decode(output["data"]["image/png"]))
            if output.get("output_type") == "stream":
                print(output["text"], end="")
            elif "text/plain" in output.get("data", {}):
                print(output["data"]["text/plain"])
    print(f"{count} figures written to {folder}")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
