"""Placeholder: being written (see the loaders issue)."""


def load_bvh(path, **kw):
    raise NotImplementedError


def parse_bvh(text, *, source="<bvh>", **kw):
    raise NotImplementedError
