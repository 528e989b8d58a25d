"""Field types shared by the schemas: strict about what the scorers read, permissive elsewhere."""

from __future__ import annotations

from typing import Annotated

from pydantic import BaseModel, ConfigDict, Field, Strict

# JSON numbers only (int or float; no strings, no booleans), finite
Number = Annotated[float, Strict(), Field(allow_inf_nan=False)]
# JSON integers only (no 3.0, no booleans)
Int = Annotated[int, Strict()]
Str = Annotated[str, Strict()]
Bool = Annotated[bool, Strict()]
Vec3 = Annotated[list[Number], Field(min_length=3, max_length=3)]


class Loose(BaseModel):
    """Real files carry more keys than the scorers read: extra keys are kept, not rejected."""

    model_config = ConfigDict(extra="allow", populate_by_name=True, defer_build=True)
