"""Array type aliases of the whole package: `numpy.typing.NDArray` of one dtype (annotations only).

>>> import numpy as np
>>> F64 == np.typing.NDArray[np.float64]
True
"""

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
F32 = npt.NDArray[np.float32]
I64 = npt.NDArray[np.int64]
I32 = npt.NDArray[np.int32]
I8 = npt.NDArray[np.int8]
U64 = npt.NDArray[np.uint64]
B8 = npt.NDArray[np.bool_]
