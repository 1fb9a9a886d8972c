#include "client/gpu/vulkan_device.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "client/gpu/vulkan_check.h"
#include "server/base/log.h"

namespace cvbar {
namespace {

int TypeRank(VkPhysicalDeviceType type, bool prefer_discrete) {
  switch (type) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return prefer_discrete ? 4 : 3;
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return prefer_discrete ? 3 : 4;
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return 2;
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      return 1;
    default:
      return 0;
  }
}

int ComputeQueueFamily(VkPhysicalDevice physical) {
  uint32_t count = 0;
  vkGetPhysicalDeviceQueueFamilyProperties(physical, &count, nullptr);
  std::vector<VkQueueFamilyProperties> families(count);
  vkGetPhysicalDeviceQueueFamilyProperties(physical, &count, families.data());
  // Prefer a compute queue family without graphics (async compute on GPUs).
  int any = -1;
  for (uint32_t i = 0; i < count; ++i) {
    if (!(families[i].queueFlags & VK_QUEUE_COMPUTE_BIT) || families[i].queueCount == 0) continue;
    if (!(families[i].queueFlags & VK_QUEUE_GRAPHICS_BIT)) return static_cast<int>(i);
    if (any < 0) any = static_cast<int>(i);
  }
  return any;
}

const char* TypeName(VkPhysicalDeviceType type) {
  switch (type) {
    case VK_PHYSICAL_DEVICE_TYPE_DISCRETE_GPU:
      return "discrete GPU";
    case VK_PHYSICAL_DEVICE_TYPE_INTEGRATED_GPU:
      return "integrated GPU";
    case VK_PHYSICAL_DEVICE_TYPE_VIRTUAL_GPU:
      return "virtual GPU";
    case VK_PHYSICAL_DEVICE_TYPE_CPU:
      return "CPU";
    default:
      return "other";
  }
}

std::string VersionString(uint32_t v) {
  return std::to_string(VK_API_VERSION_MAJOR(v)) + "." + std::to_string(VK_API_VERSION_MINOR(v)) +
         "." + std::to_string(VK_API_VERSION_PATCH(v));
}

bool IsIndex(const std::string& s) {
  return !s.empty() && s.size() <= 4 &&
         std::all_of(s.begin(), s.end(), [](char c) { return c >= '0' && c <= '9'; });
}

std::vector<std::string> DeviceExtensionNames(VkPhysicalDevice p) {
  uint32_t count = 0;
  std::vector<std::string> names;
  if (vkEnumerateDeviceExtensionProperties(p, nullptr, &count, nullptr) != VK_SUCCESS) return names;
  std::vector<VkExtensionProperties> props(count);
  if (vkEnumerateDeviceExtensionProperties(p, nullptr, &count, props.data()) != VK_SUCCESS)
    return names;
  for (const VkExtensionProperties& e : props) names.emplace_back(e.extensionName);
  return names;
}

bool Contains(const std::vector<std::string>& names, const char* name) {
  return std::find(names.begin(), names.end(), name) != names.end();
}

}  // namespace

bool VulkanDevice::has_extension(const char* name) const { return Contains(extensions_, name); }

Result<std::vector<PhysicalDeviceInfo>> ListPhysicalDevices(const VulkanInstance& instance) {
  CVBAR_CHECK(instance.handle() != VK_NULL_HANDLE);
  uint32_t count = 0;
  CVBAR_VK_RETURN_IF_ERROR(vkEnumeratePhysicalDevices(instance.handle(), &count, nullptr));
  std::vector<VkPhysicalDevice> physicals(count);
  CVBAR_VK_RETURN_IF_ERROR(vkEnumeratePhysicalDevices(instance.handle(), &count, physicals.data()));
  std::vector<PhysicalDeviceInfo> out;
  for (uint32_t i = 0; i < count; ++i) {
    VkPhysicalDeviceProperties props;
    vkGetPhysicalDeviceProperties(physicals[i], &props);
    PhysicalDeviceInfo d;
    d.index = static_cast<int>(i);
    d.name = props.deviceName;
    d.type = TypeName(props.deviceType);
    d.api = VersionString(props.apiVersion);
    d.usable = props.apiVersion >= instance.api_version() && ComputeQueueFamily(physicals[i]) >= 0;
    if (props.apiVersion >= VK_API_VERSION_1_2) {
      // Driver properties are core in Vulkan 1.2.
      VkPhysicalDeviceDriverProperties driver{};
      driver.sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_DRIVER_PROPERTIES;
      VkPhysicalDeviceProperties2 props2{};
      props2.sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PROPERTIES_2;
      props2.pNext = &driver;
      vkGetPhysicalDeviceProperties2(physicals[i], &props2);
      d.driver = driver.driverName;
      if (driver.driverInfo[0] != '\0') d.driver += std::string(" ") + driver.driverInfo;
    }
    out.push_back(std::move(d));
  }
  return out;
}

std::string FormatPhysicalDevices(const std::vector<PhysicalDeviceInfo>& devices) {
  std::string s;
  for (const PhysicalDeviceInfo& d : devices) {
    s += std::to_string(d.index) + ": " + d.name + " [" + d.type;
    if (!d.driver.empty()) s += ", driver " + d.driver;
    s +=
        ", Vulkan " + d.api + (d.usable ? "" : ", not usable: no compute queue or too old") + "]\n";
  }
  return s;
}

Result<uint32_t> VulkanDevice::FindMemoryType(uint32_t type_bits, VkMemoryPropertyFlags required,
                                              VkMemoryPropertyFlags preferred) const {
  int found = -1;
  for (uint32_t i = 0; i < memory_.memoryTypeCount; ++i) {
    if (!(type_bits & (1u << i))) continue;
    VkMemoryPropertyFlags flags = memory_.memoryTypes[i].propertyFlags;
    if ((flags & required) != required) continue;
    if ((flags & preferred) == preferred) return i;
    if (found < 0) found = static_cast<int>(i);
  }
  if (found < 0) return NotFound(name_ + ": no memory type with the required properties");
  return static_cast<uint32_t>(found);
}

Status VulkanDevice::CreateCommandBufferAndFence(VkCommandBuffer* cmd, VkFence* fence) const {
  VkCommandBufferAllocateInfo alloc{};
  alloc.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO;
  alloc.commandPool = command_pool_.get();
  alloc.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  alloc.commandBufferCount = 1;
  CVBAR_VK_RETURN_IF_ERROR(vkAllocateCommandBuffers(handle(), &alloc, cmd));
  VkFenceCreateInfo info{};
  info.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO;
  CVBAR_VK_RETURN_IF_ERROR(vkCreateFence(handle(), &info, nullptr, fence));
  return OkStatus();
}

Status VulkanDevice::Submit(VkCommandBuffer cmd, VkFence fence) const {
  CVBAR_VK_RETURN_IF_ERROR(vkResetFences(handle(), 1, &fence));
  VkSubmitInfo submit{};
  submit.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO;
  submit.commandBufferCount = 1;
  submit.pCommandBuffers = &cmd;
  CVBAR_VK_RETURN_IF_ERROR(vkQueueSubmit(queue_, 1, &submit, fence));
  return OkStatus();
}

Status VulkanDevice::SubmitAndWait(const std::function<void(VkCommandBuffer)>& record) const {
  const VkDevice dev = handle();
  VkCommandBufferAllocateInfo alloc{};
  alloc.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_ALLOCATE_INFO;
  alloc.commandPool = command_pool_.get();
  alloc.level = VK_COMMAND_BUFFER_LEVEL_PRIMARY;
  alloc.commandBufferCount = 1;
  // Freed on every return, the fence first.
  VkOwned<VkCommandBuffer, FreeCommandBuffer> cmd;
  VkOwned<VkFence, vkDestroyFence> fence;
  CVBAR_VK_RETURN_IF_ERROR(
      vkAllocateCommandBuffers(dev, &alloc, cmd.Receive({dev, command_pool_.get()})));
  VkCommandBufferBeginInfo begin{};
  begin.sType = VK_STRUCTURE_TYPE_COMMAND_BUFFER_BEGIN_INFO;
  begin.flags = VK_COMMAND_BUFFER_USAGE_ONE_TIME_SUBMIT_BIT;
  CVBAR_VK_RETURN_IF_ERROR(vkBeginCommandBuffer(cmd.get(), &begin));
  record(cmd.get());
  CVBAR_VK_RETURN_IF_ERROR(vkEndCommandBuffer(cmd.get()));
  VkFenceCreateInfo fi{};
  fi.sType = VK_STRUCTURE_TYPE_FENCE_CREATE_INFO;
  CVBAR_VK_RETURN_IF_ERROR(vkCreateFence(dev, &fi, nullptr, fence.Receive(dev)));
  VkSubmitInfo submit{};
  submit.sType = VK_STRUCTURE_TYPE_SUBMIT_INFO;
  submit.commandBufferCount = 1;
  submit.pCommandBuffers = cmd.address();
  CVBAR_VK_RETURN_IF_ERROR(vkQueueSubmit(queue_, 1, &submit, fence.get()));
  CVBAR_VK_RETURN_IF_ERROR(vkWaitForFences(dev, 1, fence.address(), VK_TRUE, UINT64_MAX));
  return OkStatus();
}

void VulkanDevice::WaitIdle() const {
  if (device_) vkDeviceWaitIdle(device_.get());
}

VulkanDeviceBuilder::VulkanDeviceBuilder(const VulkanInstance& instance)
    : instance_(instance), api_version_(instance.api_version()) {
  if (const char* env = std::getenv("CVBAR_VK_DEVICE")) name_contains_ = env;
}

VulkanDeviceBuilder& VulkanDeviceBuilder::PreferDiscrete(bool prefer) {
  prefer_discrete_ = prefer;
  return *this;
}

VulkanDeviceBuilder& VulkanDeviceBuilder::RequireApiVersion(uint32_t version) {
  api_version_ = version;
  return *this;
}

VulkanDeviceBuilder& VulkanDeviceBuilder::NameContains(std::string substring) {
  name_contains_ = std::move(substring);
  return *this;
}

VulkanDeviceBuilder& VulkanDeviceBuilder::Select(std::string name_or_index) {
  index_ = -1;
  if (IsIndex(name_or_index)) {
    index_ = std::stoi(name_or_index);
    name_contains_.clear();
  } else if (!name_or_index.empty()) {
    name_contains_ = std::move(name_or_index);
  }
  return *this;
}

VulkanDeviceBuilder& VulkanDeviceBuilder::Extensions(std::vector<const char*> names) {
  extensions_ = std::move(names);
  return *this;
}

VulkanDeviceBuilder& VulkanDeviceBuilder::OptionalExtensions(std::vector<const char*> names) {
  optional_extensions_ = std::move(names);
  return *this;
}

VulkanDeviceBuilder& VulkanDeviceBuilder::StorageWriteWithoutFormat(bool require) {
  storage_write_without_format_ = require;
  return *this;
}

std::string VulkanDeviceBuilder::Unfit(VkPhysicalDevice p) const {
  const std::vector<std::string> offered = DeviceExtensionNames(p);
  for (const char* name : extensions_) {
    if (!Contains(offered, name)) return std::string("no ") + name;
  }
  if (storage_write_without_format_) {
    VkPhysicalDeviceFeatures f;
    vkGetPhysicalDeviceFeatures(p, &f);
    if (!f.shaderStorageImageWriteWithoutFormat) return "no shaderStorageImageWriteWithoutFormat";
  }
  return "";
}

Result<VulkanDevice> VulkanDeviceBuilder::Build() const {
  CVBAR_CHECK(instance_.handle() != VK_NULL_HANDLE);
  uint32_t count = 0;
  CVBAR_VK_RETURN_IF_ERROR(vkEnumeratePhysicalDevices(instance_.handle(), &count, nullptr));
  std::vector<VkPhysicalDevice> physicals(count);
  CVBAR_VK_RETURN_IF_ERROR(
      vkEnumeratePhysicalDevices(instance_.handle(), &count, physicals.data()));

  VkPhysicalDevice best = VK_NULL_HANDLE;
  int best_rank = -1;
  int best_family = -1;
  std::string unfit;  // the candidates that lack an extension, a surface or a feature
  for (uint32_t i = 0; i < count; ++i) {
    VkPhysicalDevice p = physicals[i];
    if (index_ >= 0 && static_cast<int>(i) != index_) continue;
    VkPhysicalDeviceProperties props;
    vkGetPhysicalDeviceProperties(p, &props);
    if (props.apiVersion < api_version_) continue;
    int family = ComputeQueueFamily(p);
    if (family < 0) continue;
    std::string name = props.deviceName;
    if (!name_contains_.empty() && name.find(name_contains_) == std::string::npos) continue;
    if (std::string why = Unfit(p); !why.empty()) {
      unfit += (unfit.empty() ? "" : "; ") + name + ": " + why;
      continue;
    }
    int rank = TypeRank(props.deviceType, prefer_discrete_);
    if (rank > best_rank) {
      best = p;
      best_rank = rank;
      best_family = family;
    }
  }
  if (best == VK_NULL_HANDLE) {
    std::string what = "no Vulkan device with compute and Vulkan " +
                       std::to_string(VK_API_VERSION_MAJOR(api_version_)) + "." +
                       std::to_string(VK_API_VERSION_MINOR(api_version_));
    std::string looked = "the Vulkan loader's drivers";
    if (!name_contains_.empty()) looked = "a name containing '" + name_contains_ + "'";
    if (index_ >= 0) looked = "device index " + std::to_string(index_);
    std::string found;
    for (uint32_t i = 0; i < count; ++i) {
      VkPhysicalDeviceProperties props;
      vkGetPhysicalDeviceProperties(physicals[i], &props);
      found += (i == 0 ? ": " : ", ") + std::to_string(i) + " " + props.deviceName;
    }
    if (count == 0) found = "; is Mesa lavapipe (mesa-vulkan-drivers) installed?";
    if (!unfit.empty()) found += "; unfit: " + unfit;
    return Unavailable(what + " (looked for " + looked + "; " + std::to_string(count) +
                       " devices found" + found + ")");
  }

  VulkanDevice device;
  device.physical_ = best;
  device.queue_family_ = static_cast<uint32_t>(best_family);
  vkGetPhysicalDeviceProperties(best, &device.properties_);
  vkGetPhysicalDeviceMemoryProperties(best, &device.memory_);
  device.name_ = device.properties_.deviceName;

  float priority = 1.0f;
  VkDeviceQueueCreateInfo queue{};
  queue.sType = VK_STRUCTURE_TYPE_DEVICE_QUEUE_CREATE_INFO;
  queue.queueFamilyIndex = device.queue_family_;
  queue.queueCount = 1;
  queue.pQueuePriorities = &priority;
  VkPhysicalDeviceFeatures features{};
  {
    // On wherever supported (required with StorageWriteWithoutFormat()).
    VkPhysicalDeviceFeatures supported;
    vkGetPhysicalDeviceFeatures(best, &supported);
    features.shaderStorageImageWriteWithoutFormat = supported.shaderStorageImageWriteWithoutFormat;
  }
  const std::vector<std::string> offered = DeviceExtensionNames(best);
  std::vector<const char*> enabled = extensions_;
  for (const char* name : optional_extensions_) {
    if (Contains(offered, name)) enabled.push_back(name);
  }
  device.extensions_.assign(enabled.begin(), enabled.end());
  // The present id, present wait and present barrier extensions are only
  // usable with their features: queried, and an extension whose feature the
  // device lacks is left out.
  VkPhysicalDevicePresentIdFeaturesKHR present_id{};
  present_id.sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PRESENT_ID_FEATURES_KHR;
  VkPhysicalDevicePresentWaitFeaturesKHR present_wait{};
  present_wait.sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PRESENT_WAIT_FEATURES_KHR;
  present_wait.pNext = &present_id;
  VkPhysicalDevicePresentBarrierFeaturesNV present_barrier{};
  present_barrier.sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_PRESENT_BARRIER_FEATURES_NV;
  present_barrier.pNext = &present_wait;
  VkPhysicalDeviceFeatures2 query{};
  query.sType = VK_STRUCTURE_TYPE_PHYSICAL_DEVICE_FEATURES_2;
  query.pNext = &present_barrier;
  vkGetPhysicalDeviceFeatures2(best, &query);
  auto keep_if = [&](const char* name, VkBool32 supported, VkBool32* enable) {
    const bool on = supported && device.has_extension(name);
    *enable = on ? VK_TRUE : VK_FALSE;
    if (!on) {
      enabled.erase(std::remove_if(enabled.begin(), enabled.end(),
                                   [name](const char* e) { return std::strcmp(e, name) == 0; }),
                    enabled.end());
    }
    return on;
  };
  const bool has_id =
      keep_if(VK_KHR_PRESENT_ID_EXTENSION_NAME, present_id.presentId, &present_id.presentId);
  const bool has_wait = keep_if(VK_KHR_PRESENT_WAIT_EXTENSION_NAME,
                                present_wait.presentWait && has_id, &present_wait.presentWait);
  const bool has_barrier = keep_if(VK_NV_PRESENT_BARRIER_EXTENSION_NAME,
                                   present_barrier.presentBarrier, &present_barrier.presentBarrier);
  device.extensions_.assign(enabled.begin(), enabled.end());
  // The chain of the enabled ones only.
  void* chain = nullptr;
  for (auto [on, feature] :
       {std::pair<bool, VkBaseOutStructure*>{has_id,
                                             reinterpret_cast<VkBaseOutStructure*>(&present_id)},
        {has_wait, reinterpret_cast<VkBaseOutStructure*>(&present_wait)},
        {has_barrier, reinterpret_cast<VkBaseOutStructure*>(&present_barrier)}}) {
    if (!on) continue;
    feature->pNext = static_cast<VkBaseOutStructure*>(chain);
    chain = feature;
  }
  VkDeviceCreateInfo info{};
  info.sType = VK_STRUCTURE_TYPE_DEVICE_CREATE_INFO;
  info.pNext = chain;
  info.queueCreateInfoCount = 1;
  info.pQueueCreateInfos = &queue;
  info.pEnabledFeatures = &features;
  info.enabledExtensionCount = static_cast<uint32_t>(enabled.size());
  info.ppEnabledExtensionNames = enabled.data();
  CVBAR_VK_RETURN_IF_ERROR(vkCreateDevice(best, &info, nullptr, device.device_.Receive()));
  vkGetDeviceQueue(device.handle(), device.queue_family_, 0, &device.queue_);

  VkCommandPoolCreateInfo pool{};

  pool.sType = VK_STRUCTURE_TYPE_COMMAND_POOL_CREATE_INFO;
  pool.flags = VK_COMMAND_POOL_CREATE_RESET_COMMAND_BUFFER_BIT;
  pool.queueFamilyIndex = device.queue_family_;
  CVBAR_VK_RETURN_IF_ERROR(vkCreateCommandPool(device.handle(), &pool, nullptr,
                                               device.command_pool_.Receive(device.handle())));
  CVBAR_LOG(kInfo, "render", "Vulkan device: %s (queue family %u)", device.name_.c_str(),
            device.queue_family_);
  return device;
}

}  // namespace cvbar
