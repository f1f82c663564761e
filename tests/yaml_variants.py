"""Test helper shared by the scenario tests: a modified copy of a parsed YAML document."""
import copy


def variant(doc, **changes):
    """Deep copy of ``doc`` with ``changes`` applied; a key ``a__b__0__c`` addresses
    ``doc['a']['b'][0]['c']``, a value of ``None`` deletes the key."""
    d = copy.deepcopy(doc)
    for path, value in changes.items():
        node = d
        keys = path.split("__")
        for k in keys[:-1]:
            node = node[int(k)] if isinstance(node, list) else node[k]
        if value is None:
            node.pop(keys[-1], None)
        else:
            node[keys[-1]] = value
    return d
