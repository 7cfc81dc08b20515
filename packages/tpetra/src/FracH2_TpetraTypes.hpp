// The Tpetra types FracH2's adapters are instantiated for.  Debian's Trilinos 13.2
// instantiates Tpetra for SC = double, LO = int, GO = long long on the Serial node;
// the adapters are templates (decl/def split, as in Tpetra) explicitly instantiated
// for exactly these in the .cpp files, so user code includes only the _decl headers.
#pragma once

#include <Tpetra_Map_decl.hpp>
#include <Tpetra_MultiVector_decl.hpp>
#include <Tpetra_Operator.hpp>

namespace frach2 {

using Scalar = double;
using LocalOrdinal = int;
using GlobalOrdinal = long long;
using Node = Tpetra::Map<>::node_type;

using map_type = Tpetra::Map<LocalOrdinal, GlobalOrdinal, Node>;
using multivector_type = Tpetra::MultiVector<Scalar, LocalOrdinal, GlobalOrdinal, Node>;
using operator_type = Tpetra::Operator<Scalar, LocalOrdinal, GlobalOrdinal, Node>;

}  // namespace frach2
