// The message of the InputError that `f` throws, for tests that check what a bad input is told (file, field,
// value, rule). A call that throws nothing fails the test (and returns ""), so a check for a phrase in the
// message can never pass by accident.
#pragma once

#include <gtest/gtest.h>

#include <string>

#include "core/error.h"

namespace geogs::test {

template <typename F>
std::string inputErrorOf(F&& f) {
  try {
    f();
  } catch (const InputError& e) {
    return e.what();
  }
  ADD_FAILURE() << "no InputError thrown";
  return "";
}

}  // namespace geogs::test
