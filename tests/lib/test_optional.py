"""gelnet.lib.optional.require: import an optional module or say which pip package to install."""

import pytest

import gelnet.io._registry
from gelnet.errors import MissingDependencyError
from gelnet.lib.optional import require


def test_require_names_the_package():
    assert require("json", "json", "Reading JSON").__name__ == "json"
    with pytest.raises(MissingDependencyError, match="pip install no-such-pkg"):
        require("gelnet_no_such_module", "no-such-pkg", "Testing")
    assert gelnet.io._registry.require is require  # io's name for it
