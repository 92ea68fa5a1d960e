"""Markdown tables as the tests read them: ``DataFrame.to_markdown`` pads every cell to its
column's width; ``squeeze`` takes the padding out (``| X1   |`` -> ``| X1 |``, ``|----|``
-> ``|---|``), so a test names a row by its cells."""
import re


def squeeze(text: str) -> str:
    out = []
    for line in text.splitlines(keepends=True):
        if line.startswith("|"):
            line = re.sub(r"\|-{3,}(?=\|)", "|---", line)
            line = re.sub(r" {2,}", " ", line)
        out.append(line)
    return "".join(out)
