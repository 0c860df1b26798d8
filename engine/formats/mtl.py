"""Placeholder: being written (see the loaders issue)."""


def load_mtl(path, **kw):
    raise NotImplementedError


def parse_mtl(text, *, source="<mtl>", **kw):
    raise NotImplementedError
