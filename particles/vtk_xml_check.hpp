#pragma once
// A strict check of a VTK XML unstructured-grid file (.vtu) before VTK reads it. VTK 9.1's XML
// reader dereferences null pointers or allocates without bound on malformed files (an unknown
// element, a missing or unknown attribute value, a corrupt compressed-block header: found by
// make fuzz), so the file is checked first: well-formed tags in the VTK tree (VTKFile >
// UnstructuredGrid > FieldData | Piece > PointData | CellData | Points | Cells > DataArray),
// the attributes VTK relies on present and of a known value or a number in range, sizes no
// larger than the file can hold, appended block headers within the data, and the closing tags
// at the end (else the file is truncated). No VTK here.
#include <string>

namespace lungmps {

// Throws InputError naming `path` and what is wrong.
void check_vtk_xml_file(const std::string& path);

}  // namespace lungmps
