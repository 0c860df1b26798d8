"""Placeholder: being written (see the loaders issue)."""


def load_obj(path, **kw):
    raise NotImplementedError


def parse_obj(text, *, source="<obj>", **kw):
    raise NotImplementedError
