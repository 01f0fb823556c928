#pragma once
// The one identity of a rocket (model/rocket.hpp's Rocket), for every cache keyed by a
// rocket (the misalignment rate map, estimation/mallaunch) and for batch's --resume check.

#include <cstdint>

#include "lever/model/rocket.hpp"

namespace lever {

/// A 64-bit FNV-1a hash of every field of the rocket, the name included, numbers by their
/// bit patterns: the same rocket gives the same value in every run, build and thread, and
/// any changed field (even by one ulp) a different one.
///
/// A new field of Rocket or RigidBody cannot be forgotten: the function unpacks the structs
/// with structured bindings, which stop compiling when the member count changes (rocket.cpp).
/// That guard was chosen over a static_assert on sizeof (a new field may fit into padding,
/// and a std::string's size says nothing) and over a separate field table (which could
/// drift from the struct itself).
std::uint64_t rocket_fingerprint(const Rocket& rocket);

}  // namespace lever
