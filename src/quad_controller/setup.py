"""Install rules for the quad_controller ament_python package."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = 'quad_controller'

setup(
    name=PACKAGE,
    version='0.1.0',
    packages=find_packages(exclude=['test']),
    data_files=[
        ('share/ament_index/resource_index/packages', ['resource/' + PACKAGE]),
        ('share/' + PACKAGE, ['package.xml']),
        ('share/' + PACKAGE + '/config', glob('config/*.yaml')),
    ],
    install_requires=['setuptools'],
    zip_safe=True,
    maintainer='APF quadrotor maintainers',
    maintainer_email='maintainers@apf-quadrotor.invalid',
    description='Cascaded PD velocity controller and rotor mixer for a quadrotor.',
    license='Apache-2.0',
    entry_points={
        'console_scripts': [
            'quad_controller_node = quad_controller.node:main',
        ],
    },
)
