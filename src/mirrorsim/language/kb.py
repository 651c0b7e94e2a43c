"""The robot's knowledge base of the scene, in a real logic engine (clingo).

Thesis 4.3.5 and 4.5.2: the state of the world is a set of atomic sentences generated from
the sensors through the lexicon (``red(o1)``, ``circle(o1)``, ``left_of(o1, o2)``); the
parser turns an utterance into a query such as ``rect(X), above(X, Y), red(Y)``; only the
spatial fluents change when the robot moves an object.

The knowledge base is an immutable value: :meth:`KnowledgeBase.moved` returns a new one
with the spatial facts of the moved objects replaced and every attribute fact kept.
Queries are answered by clingo (answer set programming): the facts and one rule
``ans(V1, ..., Vk) :- BODY.`` are grounded and solved, and the shown ``ans`` atoms are
the answers. A scene of a dozen objects is answered in about a millisecond.
"""

from __future__ import annotations

import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import clingo

__all__ = ["KnowledgeBase", "QueryError", "parse_query_variables"]

_IDENT = re.compile(r"^[a-z][A-Za-z0-9_]*$")
_VAR = re.compile(r"\b([A-Z][A-Za-z0-9_]*)\b")


class QueryError(ValueError):
    """A query that clingo cannot read, or that names no variable."""


def _check_ident(name: str, what: str) -> str:
    if not _IDENT.match(name):
        raise ValueError(
            f"{what} {name!r} is not a logic constant: expected a lower-case letter "
            "followed by letters, digits or '_'"
        )
    return name


def parse_query_variables(body: str) -> list[str]:
    """The variables of a query body, in order of first appearance (``X`` before ``Y``)."""
    seen: list[str] = []
    for v in _VAR.findall(body):
        if v not in seen:
            seen.append(v)
    return seen


@dataclass(frozen=True)
class KnowledgeBase:
    """Facts about a scene: unary attributes and binary spatial relations.

    Attributes
    ----------
    objects : tuple of str
        Object constants (``o1``, ``o2``, ...), in scene order.
    attributes : tuple of (predicate, object)
        Unary facts such as ``("red", "o1")``: they do not change when objects move.
    relations : tuple of (predicate, object, object)
        Spatial facts such as ``("left_of", "o1", "o2")``: the fluents of 4.5.2.
    """

    objects: tuple[str, ...]
    attributes: tuple[tuple[str, str], ...] = ()
    relations: tuple[tuple[str, str, str], ...] = ()

    @classmethod
    def from_facts(
        cls,
        objects: Sequence[str],
        attributes: Mapping[str, Iterable[str]] | Iterable[tuple[str, str]] = (),
        relations: Iterable[tuple[str, str, str]] = (),
    ) -> KnowledgeBase:
        """Build a knowledge base, checking every name.

        Parameters
        ----------
        objects : object constants
        attributes : either ``{object: [predicate, ...]}`` or pairs ``(predicate, object)``
        relations : triples ``(predicate, subject, object)``
        """
        objs = tuple(_check_ident(o, "object") for o in objects)
        if len(set(objs)) != len(objs):
            raise ValueError("object names must be unique")
        known = set(objs)
        if isinstance(attributes, Mapping):
            pairs = [(p, o) for o, preds in attributes.items() for p in preds]
        else:
            pairs = list(attributes)
        attrs = []
        for p, o in pairs:
            _check_ident(p, "predicate")
            if o not in known:
                raise ValueError(f"attribute {p}({o}) names an unknown object {o!r}")
            attrs.append((p, o))
        rels = []
        for p, a, b in relations:
            _check_ident(p, "predicate")
            for o in (a, b):
                if o not in known:
                    raise ValueError(f"relation {p}({a}, {b}) names an unknown object {o!r}")
            rels.append((p, a, b))
        # Attribute order is kept as given (it is the word order of generated phrases).
        return cls(objs, tuple(dict.fromkeys(attrs)), tuple(sorted(set(rels))))

    # ------------------------------------------------------------------ facts

    def program(self) -> str:
        """The facts as a logic program."""
        lines = [f"object({o})." for o in self.objects]
        lines += [f"{p}({o})." for p, o in self.attributes]
        lines += [f"{p}({a},{b})." for p, a, b in self.relations]
        return "\n".join(lines) + "\n"

    def predicates(self) -> dict[str, int]:
        """Every predicate with its arity."""
        out = {p: 1 for p, _ in self.attributes}
        out.update({p: 2 for p, _, _ in self.relations})
        return out

    def attributes_of(self, obj: str) -> list[str]:
        """The unary predicates that hold of ``obj``."""
        return [p for p, o in self.attributes if o == obj]

    def moved(self, relations: Iterable[tuple[str, str, str]]) -> KnowledgeBase:
        """A new knowledge base after the robot moved objects: spatial facts replaced.

        Attribute facts (colour, shape, size) are kept as they are; only the fluents change
        (thesis 4.5.2).
        """
        return KnowledgeBase.from_facts(self.objects, self.attributes, relations)

    # ------------------------------------------------------------------ queries

    def query(self, body: str, variables: Sequence[str] | None = None) -> list[tuple[str, ...]]:
        """All bindings of ``variables`` that satisfy the conjunctive query ``body``.

        Parameters
        ----------
        body : str
            A clingo rule body, e.g. ``"rect(X), above(X, Y), red(Y)"``; negation as failure
            (``not red(X)``) and comparisons (``X != Y``) are allowed.
        variables : sequence of str, optional
            The variables to return, default all variables of the body in order.

        Returns
        -------
        list of tuple of str
            The distinct answers, sorted in scene order of their first element.

        Raises
        ------
        QueryError
            If the body names no variable or clingo cannot parse it.
        """
        vars_ = list(variables) if variables is not None else parse_query_variables(body)
        if not vars_:
            raise QueryError(f"query {body!r} has no variable to answer for")
        # Every answer variable ranges over objects, so that "not p(X)" is safe.
        guard = ", ".join(f"object({v})" for v in vars_)
        head = f"ans({', '.join(vars_)})"
        rule = f"{head} :- {guard}, {body}.\n#show ans/{len(vars_)}.\n"
        messages: list[str] = []
        ctl = clingo.Control(["--warn=none"], logger=lambda code, msg: messages.append(msg))
        try:
            ctl.add("base", [], self.program() + rule)
            ctl.ground([("base", [])])
        except RuntimeError:
            detail = messages[0].strip() if messages else "syntax error"
            raise QueryError(f"cannot read query {body!r}: {detail}") from None
        answers: list[tuple[str, ...]] = []
        with ctl.solve(yield_=True) as handle:
            for model in handle:
                for sym in model.symbols(shown=True):
                    answers.append(tuple(str(a) for a in sym.arguments))
        order = {o: i for i, o in enumerate(self.objects)}
        return sorted(set(answers), key=lambda a: tuple(order.get(x, len(order)) for x in a))

    def referents(self, body: str, variable: str = "X") -> list[str]:
        """The objects that ``variable`` can be in a query (the candidate referents)."""
        seen: list[str] = []
        for (obj,) in self.query(body, [variable]):
            if obj not in seen:
                seen.append(obj)
        return seen

    def holds(self, atom: str) -> bool:
        """Whether a ground atom such as ``red(o1)`` or ``left_of(o1,o2)`` is a fact."""
        ctl = clingo.Control(["--warn=none"])
        ctl.add("base", [], self.program() + f"yes :- {atom}.\n#show yes/0.\n")
        ctl.ground([("base", [])])
        found = False
        with ctl.solve(yield_=True) as handle:
            for model in handle:
                found = any(s.name == "yes" for s in model.symbols(shown=True))
        return found
