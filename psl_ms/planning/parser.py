"""Turn whatever a language model replied into (region, condition) pairs, then into scene steps.

Real replies are Python or JSON lists, with curly or mismatched quotes, code fences, prose around
them, trailing commas or a stray `)` (the paper's own GPT-4 replies end in `)])`). A lenient
recursive-descent parser over a small literal grammar (lists, tuples, dicts, strings, bare words)
reads all of them; nothing is ever evaluated. The filter then keeps only steps whose condition is
in the set and whose region names a scene label, and says why it dropped each of the others.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Sequence
from dataclasses import dataclass

from .base import Step

log = logging.getLogger(__name__)

_QUOTES = str.maketrans({
    "\u201c": '"', "\u201d": '"', "\u201e": '"', "\u201f": '"', "\u00ab": '"', "\u00bb": '"',
    "\u2033": '"', "\uff02": '"', "\u2018": "'", "\u2019": "'", "\u201a": "'", "\u201b": "'",
    "\u2032": "'", "\u00b4": "'", "\uff07": "'", "\uff08": "(", "\uff09": ")", "\uff3b": "[",
    "\uff3d": "]", "\uff0c": ",", "\uff1a": ":", "\u3001": ",",
})
_FENCE = re.compile(r"```[^\n`]*\n?")
_OPEN = {"[": "list", "(": "tuple", "{": "dict"}
_CLOSE = ")]}"
_QUOTE_CHARS = "\"'"
_STRING_END = ",)]}:\n"
_BARE_STOP = ",()[]{}:\"\n"
_REGION_KEYS = {"object", "region", "target", "obj", "object region", "objectregion", "location",
                "target region", "item", "entity", "name", "label"}
_PROSE_FILLERS = {"it", "them", "on", "onto", "in", "into", "inside", "to", "at", "from", "up",
                  "down", "over"}
_CONDITION_KEYS = {"condition", "operator", "op", "action", "stage termination condition",
                   "termination condition", "termination", "skill", "primitive", "stage", "verb"}


@dataclass
class _Node:
    kind: str  # list | tuple | dict
    items: list  # scalars (str), _Node, or (key, value) for dict entries


def normalize_text(reply: str) -> str:
    """Straight quotes, no code fences or inline backticks; LaTeX ``quotes`` become plain ones."""
    text = reply.replace("``", '"').translate(_QUOTES)
    text = _FENCE.sub("\n", text)
    return text.replace("`", " ")


class _Reader:
    """Lenient reader: any closer closes, EOF closes everything, quotes may be mismatched."""

    def __init__(self, text: str):
        self.s = text
        self.n = len(text)

    def skip_ws(self, i: int) -> int:
        while i < self.n and self.s[i] in " \t\r\n":
            i += 1
        return i

    def value(self, i: int) -> tuple[object, int]:
        i = self.skip_ws(i)
        if i >= self.n:
            return "", i
        ch = self.s[i]
        if ch in _OPEN:
            return self.container(i)
        if ch in _QUOTE_CHARS:
            return self.string(i)
        return self.bare(i)

    def container(self, i: int) -> tuple[_Node, int]:
        node = _Node(_OPEN[self.s[i]], [])
        i += 1
        while True:
            i = self.skip_ws(i)
            if i >= self.n:
                return node, i
            ch = self.s[i]
            if ch in _CLOSE:
                return node, i + 1
            if ch in ",;":
                i += 1
                continue
            start = i
            item, i = self.value(i)
            j = self.skip_ws(i)
            if j < self.n and self.s[j] in ":=" and self.s[j:j + 2] != "=>":
                val, i = self.value(j + 1)
                node.items.append((item, val))
            else:
                node.items.append(item)
            if i == start:  # a character no rule consumes (a stray ':'): step over it
                i += 1

    def string(self, i: int) -> tuple[str, int]:
        """A quote opens; any quote followed by a delimiter closes (so "red can' reads too)."""
        j = i + 1
        out = []
        while j < self.n:
            ch = self.s[j]
            if ch == "\\" and j + 1 < self.n:
                out.append(self.s[j + 1])
                j += 2
                continue
            if ch in _QUOTE_CHARS:
                k = j + 1
                while k < self.n and self.s[k] in " \t":
                    k += 1
                if k >= self.n or self.s[k] in _STRING_END:
                    return "".join(out).strip(_QUOTE_CHARS), j + 1
            if ch == "\n":
                return "".join(out).strip(_QUOTE_CHARS), j
            out.append(ch)
            j += 1
        return "".join(out).strip(_QUOTE_CHARS), j

    def bare(self, i: int) -> tuple[str, int]:
        j = i
        while j < self.n and self.s[j] not in _BARE_STOP:
            j += 1
        return self.s[i:j].strip(), j


def _scalar(x: object) -> bool:
    return isinstance(x, str)


def _key(text: str) -> str:
    return re.sub(r"[^a-z ]", "", text.lower().replace("_", " ").replace("/", " ")).strip()


def _orient(a: str, b: str) -> tuple[str, str]:
    """(region, condition) even when a model wrote (condition, region)."""
    if lemma_condition(a) is not None and lemma_condition(b) is None:
        return b.strip(), a.strip()
    return a.strip(), b.strip()


def _pair_from_text(text: str) -> tuple[str, str] | None:
    """A step written as prose: 'grasp the silver nut', 'silver nut: grasp', 'nut -> grasp'."""
    text = re.sub(r"^\s*(?:[-*\u2022]|\d+[.)]|step\s*\d+\s*[:.)-]?)\s*", "", text,
                  flags=re.IGNORECASE).strip().strip(".")
    if not text:
        return None
    for sep in ("->", "=>", "\u2192", ":", ",", " - ", "\t"):
        if sep in text:
            a, _, b = text.partition(sep)
            a, b = a.strip(" '\""), b.strip(" '\"")
            if a and b and (lemma_condition(a) or lemma_condition(b)):
                return _orient(a, b)
    first, _, rest = text.partition(" ")
    if rest and lemma_condition(first):
        words = rest.strip(" '\"").split()
        while len(words) > 1 and words[0].lower() in _PROSE_FILLERS:
            words.pop(0)
        return " ".join(words), first
    return None


def _pairs(node: object) -> list[tuple[str, str]]:
    if not isinstance(node, _Node):
        return []
    if node.kind == "dict":
        entries = [e for e in node.items if isinstance(e, tuple)]
        by_key = {_key(k): v for k, v in entries if _scalar(k)}
        scalars = {k: v for k, v in by_key.items() if _scalar(v)}
        region = next((v for k, v in scalars.items() if k in _REGION_KEYS), None)
        cond = next((v for k, v in scalars.items() if k in _CONDITION_KEYS), None)
        if region is not None and cond is not None:
            return [_orient(region, cond)]
        nested = [p for _, v in entries for p in _pairs(v)]
        if nested:
            return nested
        return [_orient(k, v) for k, v in entries if _scalar(k) and _scalar(v)]
    items = [x for x in node.items if not (_scalar(x) and not x.strip())]
    if len(items) == 2 and all(_scalar(x) for x in items):
        return [_orient(items[0], items[1])]
    if items and all(_scalar(x) for x in items):
        return [p for p in map(_pair_from_text, items) if p is not None]
    return [p for x in items for p in _pairs(x)]


def parse_reply(reply: str) -> list[tuple[str, str]]:
    """Every (region, condition) pair in a reply, in order; [] when it holds none.

    The first list or dict that yields pairs is the plan (prose may hold stray parentheses);
    without one, standalone tuples are gathered (one per line, say); without those, prose lines.
    """
    text = normalize_text(reply)
    reader = _Reader(text)
    tuples: list[tuple[str, str]] = []
    i = 0
    while i < len(text):
        ch = text[i]
        if ch not in _OPEN:
            i += 1
            continue
        node, end = reader.container(i)
        pairs = _pairs(node)
        if pairs and node.kind != "tuple":
            return pairs
        if pairs:
            tuples.extend(pairs)
            i = end
        else:
            i += 1
    if tuples:
        return tuples
    return [p for p in map(_pair_from_text, text.splitlines()) if p is not None]


# ---- the hallucination filter -------------------------------------------------------------

_ARTICLES = {"a", "an", "the"}
_NUMBERS = {w: str(i) for i, w in enumerate(
    "zero one two three four five six seven eight nine ten eleven twelve".split())}


def _singular(word: str) -> str:
    if len(word) <= 3 or word.isdigit():
        return word
    if word.endswith("ies"):
        return word[:-3] + "y"
    if word.endswith("sses") or word.endswith(("ches", "shes", "xes", "zes")):
        return word[:-2]
    if word.endswith("s") and not word.endswith(("ss", "us", "is")):
        return word[:-1]
    return word


def normalize_label(text: str) -> tuple[str, ...]:
    """Words that identify a label: case, articles, plurals, 'bin one' / 'bin_1' / 'bin1' agree."""
    text = text.lower().translate(_QUOTES)
    text = re.sub(r"[_\-/]", " ", text)
    text = re.sub(r"(?<=[a-z])(?=\d)|(?<=\d)(?=[a-z])", " ", text)
    text = re.sub(r"[^a-z0-9 ]", " ", text)
    words = (_NUMBERS.get(w, w) for w in text.split() if w not in _ARTICLES)
    return tuple(_singular(w) for w in words)


def lemma_condition(word: str, conditions: Sequence[str] | None = None) -> str | None:
    """The condition a word names ('Grasp', 'grasping', 'placed', 'closes'), else None."""
    from .prompt import CONDITIONS

    allowed = tuple(conditions) if conditions is not None else CONDITIONS
    w = re.sub(r"[^a-z]", "", word.lower())
    candidates = [w]
    if w.endswith("ing"):
        candidates += [w[:-3], w[:-3] + "e", w[:-4]]
    if w.endswith("ed"):
        candidates += [w[:-2], w[:-1], w[:-3]]
    if w.endswith("es"):
        candidates += [w[:-2]]
    if w.endswith("s"):
        candidates += [w[:-1]]
    return next((c for c in candidates if c in allowed), None)


class LabelMatcher:
    """Maps a model's region text to the scene label it names, or None."""

    def __init__(self, labels: Sequence[str]):
        self.labels = tuple(labels)
        self._by_words: dict[tuple[str, ...], str] = {}
        for label in self.labels:
            self._by_words.setdefault(normalize_label(label), label)

    def __call__(self, region: str) -> str | None:
        return self._by_words.get(normalize_label(region))


def filter_steps(pairs: Sequence[tuple[str, str]], labels: Sequence[str],
                 conditions: Sequence[str]) -> tuple[list[Step], list[tuple[str, str]]]:
    """Keep the steps the Sequencing module can act on; (raw step, reason) for the rest."""
    match = LabelMatcher(labels)
    steps: list[Step] = []
    dropped: list[tuple[str, str]] = []
    for region, condition in pairs:
        raw = f"({region!r}, {condition!r})"
        cond = lemma_condition(condition, conditions)
        label = match(region)
        if cond is None:
            reason = f"condition {condition!r} is not one of {', '.join(conditions)}"
        elif label is None:
            reason = f"region {region!r} matches no scene label ({', '.join(labels)})"
        else:
            steps.append(Step(label, cond))
            continue
        log.warning("dropped plan step %s: %s", raw, reason)
        dropped.append((raw, reason))
    return steps, dropped
