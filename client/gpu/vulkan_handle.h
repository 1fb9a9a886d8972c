// VkOwned: the one owning holder of a Vulkan handle, used by every wrapper
// of client/gpu and by the raw handles client/render keeps.
//
// VkOwned<VkBuffer, vkDestroyBuffer> holds a handle and the parent it was
// made from, and calls Destroy(parent, handle, nullptr) when it is reset,
// assigned over or destroyed. The parent type comes from Destroy's first
// parameter: a VkDevice for most handles, a VkInstance for instance-level
// ones, a CommandPoolRef for command buffers, none for VkInstance and
// VkDevice themselves (Destroy(handle, nullptr)). Move-only; a moved-from
// holder is empty (get() == VK_NULL_HANDLE), so a class whose handles are
// VkOwned members needs no special members of its own: they are destroyed
// in reverse declaration order, so declare them in creation order (memory,
// image, view). Member-wise move assignment frees the old members in
// declaration order, which Vulkan allows for siblings (memory before the
// image bound to it) but not for a parent and its children in one class
// (a VkDevice and its command pool): such a class assigns with
// MoveAssignByRebuild().
//
//   VkOwned<VkFence, vkDestroyFence> fence;
//   CVBAR_VK_RETURN_IF_ERROR(vkCreateFence(dev, &info, nullptr, fence.Receive(dev)));
//   vkWaitForFences(dev, 1, fence.address(), VK_TRUE, UINT64_MAX);
//
// Why not Vulkan-Hpp's vk::raii (vulkan_raii.hpp of libvulkan-dev 1.3.239):
// in that version it exists only with exceptions enabled (the whole header
// is compiled out under VULKAN_HPP_NO_EXCEPTIONS) and its constructors throw
// vk::SystemError, while cvbar returns Status and lets no exception cross an
// API; each raii object also carries a dispatcher and its parent's raii
// object, so the wrappers' C-handle API that client/render uses would change
// throughout; and it pulls about 200 000 lines of vulkan*.hpp into every file
// that includes a wrapper. This template stays on the C API and costs nothing.
#pragma once

#include <vulkan/vulkan.h>

#include <memory>
#include <type_traits>
#include <utility>

namespace cvbar {

// The parent of a command buffer: the device and the pool it came from.
struct CommandPoolRef {
  VkDevice device = VK_NULL_HANDLE;
  VkCommandPool pool = VK_NULL_HANDLE;
};

// Destroy functions in VkOwned's shape for handles that have no plain vkDestroy*.
// vkFreeCommandBuffers of one buffer.
void FreeCommandBuffer(CommandPoolRef pool, VkCommandBuffer cmd, const VkAllocationCallbacks*);
// vkDestroyDebugUtilsMessengerEXT, looked up on the instance (an extension function).
void DestroyDebugMessenger(VkInstance instance, VkDebugUtilsMessengerEXT messenger,
                           const VkAllocationCallbacks* allocator);

namespace vk_owned_internal {
struct NoParent {};
template <typename P, typename H>
P ParentOf(void (*)(P, H, const VkAllocationCallbacks*));
template <typename H>
NoParent ParentOf(void (*)(H, const VkAllocationCallbacks*));
}  // namespace vk_owned_internal

template <typename H, auto Destroy>
class VkOwned {
 public:
  using Parent = decltype(vk_owned_internal::ParentOf(Destroy));
  static constexpr bool kHasParent = !std::is_same_v<Parent, vk_owned_internal::NoParent>;

  VkOwned() = default;
  // Takes ownership of `handle` (VK_NULL_HANDLE: empty), made from `parent`.
  VkOwned(Parent parent, H handle) requires kHasParent : parent_(parent), handle_(handle) {}
  explicit VkOwned(H handle) requires(!kHasParent) : handle_(handle) {}
  ~VkOwned() { Reset(); }
  VkOwned(VkOwned&& other) noexcept
      : parent_(other.parent_), handle_(std::exchange(other.handle_, VK_NULL_HANDLE)) {}
  VkOwned& operator=(VkOwned&& other) noexcept {
    if (this != &other) {
      Reset();
      parent_ = other.parent_;
      handle_ = std::exchange(other.handle_, VK_NULL_HANDLE);
    }
    return *this;
  }
  VkOwned(const VkOwned&) = delete;
  VkOwned& operator=(const VkOwned&) = delete;

  H get() const { return handle_; }
  // For calls that take an array of handles (vkWaitForFences, pSetLayouts).
  const H* address() const { return &handle_; }
  const Parent& parent() const { return parent_; }
  explicit operator bool() const { return handle_ != VK_NULL_HANDLE; }

  // Destroys the handle held, if any; empty afterwards (the parent stays).
  void Reset() {
    if (handle_ != VK_NULL_HANDLE) {
      if constexpr (kHasParent) {
        Destroy(parent_, handle_, nullptr);
      } else {
        Destroy(handle_, nullptr);
      }
    }
    handle_ = VK_NULL_HANDLE;
  }

  // Reset(), then the slot a vkCreate* / vkAllocate* call made from `parent`
  // writes its new handle into. A failed call leaves it empty.
  H* Receive(Parent parent) requires kHasParent {
    Reset();
    parent_ = parent;
    return &handle_;
  }
  H* Receive() requires(!kHasParent) {
    Reset();
    return &handle_;
  }

 private:
  [[no_unique_address]] Parent parent_{};
  H handle_ = VK_NULL_HANDLE;
};

// Move assignment for a class that owns a parent handle and children made
// from it (VulkanDevice: the device and its command pool): destroys all of
// `self` (its destructor, children first), then move-constructs it from
// `other`. Member-wise assignment would destroy the old parent first.
template <typename T>
T& MoveAssignByRebuild(T& self, T&& other) noexcept {
  static_assert(std::is_nothrow_move_constructible_v<T>);
  if (&self != &other) {
    std::destroy_at(&self);
    std::construct_at(&self, std::move(other));
  }
  return self;
}

}  // namespace cvbar
