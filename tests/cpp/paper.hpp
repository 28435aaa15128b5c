// The paper's answer, shared by the C++ tests.
#ifndef BALLBEAM_TESTS_PAPER_HPP
#define BALLBEAM_TESTS_PAPER_HPP

#include "ballbeam/types.hpp"

/// z(0) = [x(0), lambda(0)] returned by COLNEW in the paper (Section 4), to its 13 digits.
inline ballbeam::Vec8 paper_z0() {
  ballbeam::Vec8 z;
  z << 2, 0, 0, 0, 8.525772371443, 6.960732795714, -22.53455679375, -4.002366083995;
  return z;
}

#endif  // BALLBEAM_TESTS_PAPER_HPP
